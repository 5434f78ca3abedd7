"""The review as one self-contained HTML document (:func:`to_html`, :func:`write_html`).

Everything is inline: the style sheet (screen and print), the images (PNG data
URIs, the state diagram as inline SVG) and a few lines of script (copy buttons,
opening folded sections when a link points into them). A Content-Security-Policy
forbids every request except ``data:`` images, so the document works from disk
and cannot reach the network even by mistake.

The table is untrusted input: every text taken from it, from a result or from
the command line goes through :func:`html.escape`; element ids are built from
indices and a sanitised slug, never from raw text.
"""

from __future__ import annotations

import base64
import html
import json
import re
import shlex
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from baliza.verify.report.common import KIND_TITLES, group, summary
from baliza.verify.report.text import fmt_value, summary_line
from baliza.verify.results import Result
from baliza.verify.review.build import Figure, Review
from baliza.verify.review.coverage import SOURCES, classify, comparison_status, transition_status
from baliza.verify.review.trace import NO_STEP, OTHER, category

#: colours of the verdict categories: (text, background); checked for WCAG contrast
COLOURS: Mapping[str, tuple[str, str]] = {
    "proved": ("#1b5e20", "#e3f1e4"),
    "violated": ("#8e1b1b", "#fde8e8"),
    "unknown": ("#6b4a00", "#fff3cd"),
    "note": ("#1f3f73", "#e6eef9"),
}
#: the verdict banner: (text, background)
BANNER: Mapping[str, tuple[str, str]] = {
    "proved": ("#ffffff", "#1b5e20"),
    "violated": ("#ffffff", "#b71c1c"),
    "unknown": ("#ffffff", "#7a5200"),
}
_MARK = {"proved": "✓", "violated": "✗", "unknown": "?", "note": "•"}

CSP = ("default-src 'none'; img-src data:; style-src 'unsafe-inline'; "
       "script-src 'unsafe-inline'; base-uri 'none'; form-action 'none'")


def esc(v: Any) -> str:
    """HTML-escape ``v`` (quotes too)."""
    return html.escape(str(v), quote=True)


def slug(k: int, rid: str) -> str:
    """The anchor of result ``k``: its index and its id reduced to safe characters."""
    return f"r{k}-" + re.sub(r"[^A-Za-z0-9_.-]", "_", rid)[:60]


def _fmt(v: Any) -> str:
    """A witness value as the text report prints it (``true``/``false`` for flags)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    return fmt_value(v)


# ------------------------------------------------------------------ the style sheet
def _css() -> str:
    badge = "".join(
        f".b-{k}{{color:{fg};background:{bg};border-color:{fg}}}"
        for k, (fg, bg) in COLOURS.items())
    banner = "".join(f".banner-{k}{{color:{fg};background:{bg}}}" for k, (fg, bg) in
                     BANNER.items())
    return (
        ":root{--fg:#111;--muted:#444;--line:#ccd;--code:#f6f7f9}"
        "*{box-sizing:border-box}"
        "body{font:15px/1.45 system-ui,-apple-system,'Segoe UI',Roboto,Arial,sans-serif;"
        "color:var(--fg);margin:0 auto;max-width:1100px;padding:0 18px 40px}"
        "h1{font-size:1.7em;margin:.6em 0 .2em}h2{font-size:1.35em;margin-top:1.8em;"
        "border-bottom:2px solid var(--line);padding-bottom:.2em}"
        "h3{font-size:1.12em;margin-top:1.3em}h4{font-size:1em;margin:.2em 0}"
        "code,pre,.src{font-family:'DejaVu Sans Mono',Menlo,Consolas,monospace;font-size:.86em}"
        "pre{background:var(--code);padding:8px;overflow-x:auto;white-space:pre-wrap}"
        "a{color:#0b4f9c}"
        "table{border-collapse:collapse;margin:.5em 0;width:100%}"
        "th,td{border:1px solid var(--line);padding:3px 6px;text-align:left;vertical-align:top}"
        "th{background:#eef0f4}"
        "table.meta th{width:11em}"
        ".banner{display:inline-block;font-weight:bold;font-size:1.25em;padding:.3em .8em;"
        "border-radius:6px;margin:.3em 0}"
        ".summary{color:var(--muted)}"
        "nav{position:sticky;top:0;background:#fff;border-bottom:1px solid var(--line);"
        "padding:6px 0;z-index:2}nav a{margin-right:1em}"
        ".b{display:inline-block;border:1px solid;border-radius:9px;padding:0 6px;margin:1px 2px;"
        "font-size:.8em;line-height:1.5;text-decoration:none;white-space:nowrap}"
        + badge + banner +
        ".listing{border:1px solid var(--line);background:var(--code)}"
        ".ln{display:flex;align-items:flex-start;min-height:1.4em}"
        ".ln:target,.ln.hl{background:#fff6bf}"
        ".no{flex:0 0 3.6em;text-align:right;padding-right:.8em;color:#555;user-select:none;"
        "text-decoration:none}"
        ".listing pre.src{flex:1 1 auto;white-space:pre-wrap;margin:0;padding:0;background:none;"
        "font-size:.86em;line-height:1.6}"
        ".no{line-height:1.6;font-size:.86em}"
        ".badges{flex:0 0 auto;max-width:45%}"
        ".badges>summary{cursor:pointer;list-style:none}"
        ".badges>summary::-webkit-details-marker{display:none}"
        ".badges ul{margin:2px 0 6px;padding:4px 8px 4px 20px;background:#fff;"
        "border:1px solid var(--line);font-size:.85em}"
        "article.result{border:1px solid var(--line);border-left:6px solid #999;"
        "padding:6px 12px;margin:10px 0;page-break-inside:avoid}"
        "article.c-violated{border-left-color:#b71c1c}article.c-proved{border-left-color:#1b5e20}"
        "article.c-unknown{border-left-color:#a67c00}article.c-note{border-left-color:#1f3f73}"
        "article:target{outline:3px solid #f0c000}"
        "dl.facts{display:grid;grid-template-columns:8em 1fr;margin:.3em 0;gap:0 .6em}"
        "dl.facts dt{color:var(--muted)}dl.facts dd{margin:0}"
        ".excerpt span{display:block}.excerpt .hl{background:#fff6bf}"
        "table.steps td,table.steps th{font-size:.82em;font-family:'DejaVu Sans Mono',Menlo,"
        "monospace}"
        ".cmd{display:flex;gap:.5em;align-items:center;margin:.3em 0}"
        ".cmd code{background:var(--code);padding:2px 6px;flex:1 1 auto;word-break:break-all}"
        "button.copy{font:inherit;font-size:.8em;padding:1px 8px;cursor:pointer}"
        "ul.checks{list-style:none;margin:0;padding:0;display:flex;flex-wrap:wrap}"
        "ul.checks .b{font-size:.72em}"
        "figure{margin:.6em 0}figure img{max-width:100%;height:auto;border:1px solid var(--line)}"
        "figcaption{font-size:.85em;color:var(--muted)}"
        "svg.diagram{max-width:100%;height:auto}"
        "details.group{border:1px solid var(--line);padding:4px 10px;margin:6px 0}"
        "details.group>summary{cursor:pointer;font-weight:600}"
        ".cov-exercised{background:#e3f1e4}.cov-z3{background:#e6eef9}"
        ".cov-neither{background:#fff3cd}"
        ".muted{color:var(--muted)}"
        "@page{size:A4;margin:14mm}"
        "@media print{body{max-width:none;font-size:10.5pt;padding:0}nav,button.copy{display:none}"
        "a{color:inherit;text-decoration:none}h2{page-break-after:avoid}"
        "figure,table.steps,svg.diagram{page-break-inside:avoid}"
        ".badges ul{display:none}pre{white-space:pre-wrap}}"
    )


_SCRIPT = """
(function(){
  function openTo(id){
    var el = id && document.getElementById(id);
    if(!el) return;
    for(var p = el; p; p = p.parentElement){ if(p.tagName === 'DETAILS') p.open = true; }
    el.scrollIntoView();
  }
  function fromHash(){
    var h = location.hash.slice(1);
    try { h = decodeURIComponent(h); } catch(e) {}
    openTo(h);
  }
  // a printed review is complete: every folded section prints open
  var reopen = [];
  window.addEventListener('beforeprint', function(){
    document.querySelectorAll('details:not([open]):not(.badges)').forEach(function(d){
      reopen.push(d); d.open = true; });
  });
  window.addEventListener('afterprint', function(){
    reopen.forEach(function(d){ d.open = false; }); reopen = [];
  });
  window.addEventListener('hashchange', fromHash);
  document.addEventListener('DOMContentLoaded', fromHash);
  document.addEventListener('click', function(ev){
    var a = ev.target.closest && ev.target.closest('a[href^="#"]');
    if(a){ var id = a.getAttribute('href').slice(1); setTimeout(function(){ openTo(id); }, 0); }
    var b = ev.target.closest && ev.target.closest('button.copy');
    if(!b) return;
    var text = b.getAttribute('data-cmd');
    function done(){
      b.textContent = 'Copied';
      setTimeout(function(){ b.textContent = 'Copy'; }, 1500);
    }
    function fallback(){
      var t = document.createElement('textarea'); t.value = text; document.body.appendChild(t);
      t.select(); try { document.execCommand('copy'); } catch(e) {} t.remove(); done();
    }
    if(navigator.clipboard && navigator.clipboard.writeText){
      navigator.clipboard.writeText(text).then(done, fallback);
    } else { fallback(); }
  });
})();
"""


# ------------------------------------------------------------------ pieces
def _badge(cat: str, n: int | None = None, href: str | None = None, title: str = "") -> str:
    text = f"{_MARK[cat]} {cat}" if n is None else f"{_MARK[cat]} {n} {cat}"
    t = f' title="{esc(title)}"' if title else ""
    if href:
        return f'<a class="b b-{cat}" href="#{esc(href)}"{t}>{esc(text)}</a>'
    return f'<span class="b b-{cat}"{t}>{esc(text)}</span>'


def _badges_of(idx: Iterable[int], results: Sequence[Result]) -> str:
    counts: dict[str, int] = {}
    for k in idx:
        c = category(results[k])
        counts[c] = counts.get(c, 0) + 1
    return "".join(_badge(c, counts[c]) for c in COLOURS if counts.get(c))


def _cmd(text: str) -> str:
    return (f'<div class="cmd"><code>{esc(text)}</code><button type="button" class="copy" '
            f'data-cmd="{esc(text)}" aria-label="copy the command">Copy</button></div>')


def _img(fig: Figure) -> str:
    data = base64.b64encode(fig.data).decode("ascii")
    cap = esc(fig.title)
    if fig.command:
        cap += f" — <code>{esc(fig.command)}</code>"
    return (f'<figure><img src="data:{esc(fig.mime)};base64,{data}" alt="{esc(fig.alt)}">'
            f"<figcaption>{cap}</figcaption></figure>")


def _kv_table(values: Mapping[str, Any]) -> str:
    rows = []
    for k, v in values.items():
        if isinstance(v, dict) and all(not isinstance(x, (dict, list)) for x in v.values()):
            cell = _kv_inline(v)
        elif isinstance(v, (dict, list)):
            cell = f"<pre>{esc(json.dumps(v, indent=1, default=str, allow_nan=True))}</pre>"
        else:
            cell = esc(_fmt(v))
        rows.append(f"<tr><th scope=\"row\">{esc(k)}</th><td>{cell}</td></tr>")
    return "<table>" + "".join(rows) + "</table>"


def _kv_inline(values: Mapping[str, Any] | None) -> str:
    if not values:
        return ""
    return " ".join(f"{esc(k)}={esc(_fmt(v))}" for k, v in values.items())


def step_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """A witness trace as an HTML table: step, state, transition, inputs, registers,
    outputs."""
    head = ("<tr><th>step</th><th>state</th><th>transition</th><th>inputs</th>"
            "<th>registers after</th><th>outputs</th></tr>")
    body = []
    for r in rows:
        st = r.get("state", "")
        src = r.get("source", st)
        state = esc(st) if src == st else f"{esc(src)} → {esc(st)}"
        tr = r.get("transition") or ("(error)" if r.get("error") else "(stay)")
        body.append(f"<tr><td>{esc(r.get('step', ''))}</td><td>{state}</td><td>{esc(tr)}</td>"
                    f"<td>{_kv_inline(r.get('inputs'))}</td>"
                    f"<td>{_kv_inline(r.get('registers'))}</td>"
                    f"<td>{_kv_inline(r.get('outputs'))}</td></tr>")
        if r.get("error"):
            body.append(f"<tr><td></td><td colspan=\"5\">engine: {esc(r['error'])}</td></tr>")
    return f'<table class="steps">{head}{"".join(body)}</table>'


def _fired_table(rows: Sequence[Mapping[str, Any]]) -> str:
    body = "".join(f"<tr><td>{esc(_fmt(round(float(f['t']), 2)))} s</td><td>{esc(f['rule'])}"
                   f"</td><td>{esc(f['from'])} → {esc(f['to'])}</td></tr>" for f in rows)
    return ('<table class="steps"><tr><th>t</th><th>rule fired</th><th>states</th></tr>'
            f"{body}</table>")


def _witness(r: Result) -> str:
    w = r.witness
    if not w:
        return ""
    out: list[str] = []
    if w.get("trace"):
        out.append(f"<p><strong>Witness</strong>, a {len(w['trace'])}-tick trace replayed in "
                   "floating point by the reference engine:</p>")
        out.append(step_table(w["trace"]))
    if r.kind.startswith("closed-loop"):
        out.append("<p><strong>Counterexample</strong></p>")
        plain = {k: v for k, v in w.items() if k not in ("rules_fired", "replay")}
        out.append(_kv_table(plain))
        if w.get("rules_fired"):
            out.append(_fired_table(w["rules_fired"]))
    elif w.get("state") is not None and w.get("inputs") is not None:
        out.append("<p><strong>Witness</strong>, one tick:</p>")
        out.append(step_table([{"step": 0, "state": w.get("state"), "inputs": w.get("inputs"),
                                "registers": w.get("registers")}]))
    elif not w.get("trace"):
        out.append("<p><strong>Witness</strong></p>")
        out.append(_kv_table(w))
    return "".join(out)


def _excerpt(review: Review, r: Result, lines: Sequence[str]) -> str:
    loc = r.location
    if loc is None or loc.file != review.table.file or not 1 <= loc.line <= len(lines):
        return ""
    lo, hi = max(1, loc.line - 2), min(len(lines), loc.line + 2)
    body = []
    for n in range(lo, hi + 1):
        text = f"{n:4d}  {lines[n - 1]}"
        cls = ' class="hl"' if n == loc.line else ""
        body.append(f"<span{cls}>{esc(text)}</span>")
    return f'<pre class="excerpt">{"".join(body)}</pre>'


def _result(review: Review, k: int, r: Result, lines: Sequence[str], level: int = 4) -> str:
    cat = category(r)
    loc = r.location
    where = ""
    if loc is not None:
        text = f"{loc.file}:{loc.line}:{loc.column}"
        where = (f'<a href="#L{loc.line}">{esc(text)}</a>' if loc.file == review.table.file
                 else esc(text))
    counts = "decides the verdict" if review.report.counts(r) else "reported only"
    parts = [
        f'<article class="result c-{cat}" id="{slug(k, r.id)}">',
        f"<h{level}>{_badge(cat)} <code>{esc(r.id)}</code></h{level}>",
        '<dl class="facts">',
        f"<dt>verdict</dt><dd>{esc(r.verdict.value)}</dd>",
        f"<dt>severity</dt><dd>{esc(r.severity)} ({counts})</dd>",
        f"<dt>check</dt><dd>{esc(KIND_TITLES.get(group(r.kind), r.kind))}: "
        f"<code>{esc(r.kind)}</code></dd>",
        f"<dt>location</dt><dd>{where or '—'}</dd>",
        f"<dt>time</dt><dd>{r.seconds:.3f} s</dd>",
        "</dl>",
        f"<p>{esc(r.message)}</p>",
        _excerpt(review, r, lines),
        _witness(r),
    ]
    for fig in review.figures.get(r.id, []):
        parts.append(_img(fig))
    if r.details:
        parts.append("<details><summary>details of the check</summary><pre>"
                     f"{esc(json.dumps(dict(r.details), indent=1, default=str))}</pre></details>")
    rep = review.replays.get(r.id)
    if rep:
        parts.append(f"<p class=\"muted\">{'replay' if 'sim' in rep.split()[:2] else 'reproduce'}"
                     ":</p>" + _cmd(rep))
    parts.append("</article>")
    return "".join(parts)


# ------------------------------------------------------------------ sections
def _header(review: Review) -> str:
    rep = review.report
    v = rep.verdict.value
    env = review.environment
    s = review.settings
    budgets = (f"search: {s['search_method']}, space {s['search_space']}, budget "
               f"{s['search_budget']} simulations (+ as many shrinking), seed "
               f"{s['search_seed']}; solver: depth {s['depth']}, k-induction up to "
               f"{s['induction']}, rlimit {s['rlimit']:,} per query, backstop "
               f"{s['timeout']:g} s")
    if s.get("sweep"):
        sw = s["sweep"]
        budgets += (f"; sweep: {sw['d'][2]} x {sw['p'][2]} cells, d {sw['d'][0]:g}..{sw['d'][1]:g}"
                    f" mm, p {sw['p'][0]:g}..{sw['p'][1]:g} mm, noise off, 1 seed per cell")
    flags = [f for f in ("max_step", "no_missing", "strict") if s.get(f)]
    if s.get("odometer"):
        flags.append(f"odometer={s['odometer']}")
    t = review.table
    rows = [
        ("table", f"<code>{esc(t.id)}</code>" + (f" — {esc(t.source)}" if t.source else "")),
        ("file", f"<code>{esc(t.file)}</code>"),
        ("SHA-256", f"<code>{esc(review.sha256)}</code>"),
        ("versions", ", ".join(f"{esc(k)} {esc(env[k])}" for k in
                               ("baliza", "Python", "z3", "numpy", "shapely"))),
        ("command", f"<code>{esc(shlex.join(review.argv))}</code>"),
        ("seeds and budgets", esc(budgets)),
        ("assumptions", esc(", ".join(flags) or "none (the defaults of baliza verify)")),
        ("date", esc(env["date"])),
        ("machine", esc(env["machine"])),
        ("time", f"{review.seconds:.1f} s for the whole report ({rep.seconds:.1f} s the checks)"),
    ]
    meta = "".join(f'<tr><th scope="row">{k}</th><td>{val}</td></tr>' for k, val in rows)
    doc = f"<p>{esc(t.doc)}</p>" if t.doc else ""
    return (f"<header><h1>Review of rule table <code>{esc(t.id)}</code></h1>"
            f'<p><span class="banner banner-{v}" id="verdict">verdict: {esc(v.upper())} '
            f"(exit {rep.exit_code})</span></p>"
            f'<p class="summary">{esc(summary_line(rep))}</p>{doc}'
            f'<table class="meta">{meta}</table></header>')


def _nav() -> str:
    items = [("traceability", "Traceability"), ("table", "Rule table"),
             ("results", "Results"), ("diagram", "State diagram"), ("map", "(d, p) map"),
             ("coverage", "Coverage"), ("reproduction", "Reproduction")]
    return ('<nav aria-label="sections">' + "".join(f'<a href="#{a}">{t}</a>' for a, t in items)
            + "</nav>")


def _traceability(review: Review) -> str:
    results = review.report.results
    rows = []
    for row in review.steps:
        states = [e for e in row.elements if e.kind == "state"]
        trans = [e for e in row.elements if e.kind == "transition"]

        def links(els: Sequence[Any]) -> str:
            return "<br>".join(f'<a href="#L{e.line}" title="{esc(e.step)}"><code>'
                               f"{esc(e.name)}</code></a>" for e in els) or "—"

        checks = "".join(
            f'<li><a class="b b-{category(results[k])}" href="#{slug(k, results[k].id)}" '
            f'title="{esc(results[k].message)}">{_MARK[category(results[k])]} '
            f"{esc(results[k].id)}</a></li>"
            for k in sorted(row.results, key=lambda k: (_order(results[k]), k)))
        checks = f'<ul class="checks">{checks}</ul>' if checks else ""
        anchor = re.sub(r"[^a-z0-9]+", "-", row.label.lower()).strip("-")
        label = esc(row.label) if row.label not in (NO_STEP, OTHER) else \
            f"<em>{esc(row.label)}</em>"
        if row.label == OTHER:
            what = ('<td colspan="2">results about declarations, invariants, acceptance '
                    "criteria or the table as a whole</td>")
        else:
            what = f"<td>{links(states)}</td><td>{links(trans)}</td>"
        rows.append(f'<tr id="{anchor}"><th scope="row">{label}</th>{what}'
                    f"<td>{_badges_of(row.results, results) or '—'}"
                    f"</td><td>{checks or '—'}</td></tr>")
    return ('<section id="traceability" aria-labelledby="h-traceability">'
            '<h2 id="h-traceability">Traceability matrix</h2>'
            "<p>One row per paper step, read from the <code>step:</code> citation of every state "
            "and transition. A link goes to the element's lines in the rule table; each badge on "
            "the right is one result about those elements (its location lies within their lines, "
            "or its id names them) and goes to that result.</p>"
            '<table><tr><th scope="col">step</th><th scope="col">states</th>'
            '<th scope="col">transitions</th><th scope="col">verdicts</th>'
            f'<th scope="col">checks</th></tr>{"".join(rows)}</table></section>')


def _listing(review: Review, lines: Sequence[str]) -> str:
    results = review.report.results
    at: dict[int, list[int]] = {}
    for k, r in enumerate(results):
        if r.location is not None and r.location.file == review.table.file:
            at.setdefault(r.location.line, []).append(k)
    out = []
    for n, text in enumerate(lines, start=1):
        badges = ""
        if n in at:
            items = "".join(
                f'<li>{_badge(category(results[k]))} <a href="#{slug(k, results[k].id)}">'
                f"<code>{esc(results[k].id)}</code></a></li>" for k in at[n])
            badges = (f'<details class="badges"><summary>{_badges_of(at[n], results)}'
                      f"</summary><ul>{items}</ul></details>")
        out.append(f'<div class="ln" id="L{n}"><a class="no" href="#L{n}">{n}</a>'
                   f'<pre class="src">{esc(text) or " "}</pre>{badges}</div>')
    return ('<section id="table" aria-labelledby="h-table"><h2 id="h-table">The rule table</h2>'
            f"<p><code>{esc(review.table.file)}</code>, {len(lines)} lines. The badges of a line "
            "count the results located there; a click lists them, with links.</p>"
            f'<div class="listing">{"".join(out)}</div></section>')


def _order(r: Result) -> int:
    """Findings first: violated errors, warnings, unknown errors, ..., proofs last."""
    cat = category(r)
    sev = {"error": 0, "warning": 1, "info": 2}.get(r.severity, 3)
    return {"violated": 0, "unknown": 10, "note": 20, "proved": 30}[cat] + sev


def _results(review: Review, lines: Sequence[str]) -> str:
    results = review.report.results
    order = sorted(range(len(results)), key=lambda k: (_order(results[k]), k))
    findings = [k for k in order if category(results[k]) in ("violated", "unknown")
                and results[k].severity != "info"]
    notes = [k for k in order if k not in findings and category(results[k]) != "proved"]
    proofs = [k for k in order if category(results[k]) == "proved"]
    s = summary(review.report)
    parts = ['<section id="results" aria-labelledby="h-results"><h2 id="h-results">Results</h2>',
             f"<p>{s['results']} results: {s['proved']} proved, {s['violated']} violated "
             f"({s['errors']} errors, {s['warnings']} warnings, {s['notes']} notes), "
             f"{s['unknown']} unknown. Findings first; the routine proofs are folded by "
             "check.</p>",
             f'<h3 id="findings">Findings ({len(findings)})</h3>']
    parts += [_result(review, k, results[k], lines) for k in findings] or \
        ["<p>No violated or unknown result of severity error or warning.</p>"]
    parts.append(f'<h3 id="notes">Notes and searches ({len(notes)})</h3>')
    parts += [_result(review, k, results[k], lines) for k in notes] or ["<p>None.</p>"]
    parts.append(f'<h3 id="proofs">Proofs ({len(proofs)})</h3>')
    groups: dict[str, list[int]] = {}
    for k in proofs:
        groups.setdefault(group(results[k].kind), []).append(k)
    for g, ks in groups.items():
        parts.append(f'<details class="group" id="proofs-{esc(re.sub("[^a-z0-9-]", "-", g))}">'
                     f"<summary>{esc(KIND_TITLES.get(g, g))}: {len(ks)} proved</summary>")
        parts += [_result(review, k, results[k], lines) for k in ks]
        parts.append("</details>")
    parts.append("</section>")
    return "".join(parts)


def _diagram(review: Review) -> str:
    return ('<section id="diagram" aria-labelledby="h-diagram"><h2 id="h-diagram">State diagram'
            "</h2><p>Every transition with its priority among those leaving its state, its id "
            "and its guard, as loaded from the table; dashed edges go back or skip ranks. The "
            "initial state has the dot, final states a double border.</p>"
            f"{review.diagram}</section>")


def _map(review: Review) -> str:
    parts = ['<section id="map" aria-labelledby="h-map"><h2 id="h-map">The (d, p) map</h2>']
    sw = review.sweep
    if review.sweep_map is not None and sw is not None:
        counts = ", ".join(f"{esc(k)} {v}" for k, v in sw.counts.items())
        parts.append(f"<p>A coarse sweep by the batch kernel, noise-free, one run per cell: "
                     f"d from {sw.d[0]:g} to {sw.d[1]:g} mm ({sw.d[2]} values), p from "
                     f"{sw.p[0]:g} to {sw.p[1]:g} mm ({sw.p[2]} values), in {sw.seconds:.1f} s. "
                     f"Cells: {counts}. The black line is the verifier's boundary p*(d) of "
                     "Eq. 5 with R = R_min (geometry check <code>geometry.boundary</code>).</p>")
        if sw.note:
            parts.append(f"<p>{esc(sw.note)}</p>")
        parts.append(_img(review.sweep_map))
    else:
        parts.append("<p>No sweep was run (<code>--sweep-cells 0</code>).</p>")
    parts.append(_certificate(review))
    parts.append("</section>")
    return "".join(parts)


def _certificate(review: Review) -> str:
    """The certificate of ``baliza certify`` included with ``--certify``, or how to get one."""
    from baliza.verify.certify.report import uncertainty_text

    cert = review.certificate
    head = '<h3 id="certificate">Certificate</h3>'
    if cert is None or review.certificate_map is None:
        return (head + "<p>No certificate included. <code>baliza certify "
                f"{esc(review.rules)} --json &gt; cert.json</code> proves a verdict for every "
                "run of every (d, p) cell; <code>baliza report ... --certify cert.json</code> "
                "shows it here. The coarse certificate of <code>baliza verify</code> (a few "
                "cells) is the result <code>closed-loop.certify</code> above.</p>")
    s = cert.spec
    counts, areas = cert.counts(), cert.areas()
    total = sum(areas.values()) or 1.0
    rows = "".join(f"<tr><td>{esc(v)}</td><td>{counts[v]}</td><td>{100 * areas[v] / total:.2f} %"
                   "</td></tr>" for v in counts if counts[v])
    undecided = [c for c in cert.cells if c.verdict in ("violated", "unknown")]
    items = "".join(
        f"<li>{esc(c.verdict)}: d {c.box[0]:g}..{c.box[1]:g}, p {c.box[2]:g}..{c.box[3]:g} mm: "
        f"{esc(c.reason)}"
        + (f" <code>{esc(c.witness['replay'])}</code>" if c.witness else "") + "</li>"
        for c in undecided[:40])
    more = f"<p>... and {len(undecided) - 40} more.</p>" if len(undecided) > 40 else ""
    return (head + f"<p>What <code>baliza certify</code> proved for every run of each cell: d "
            f"{s.d[0]:g}..{s.d[1]:g} mm, p {s.p[0]:g}..{s.p[1]:g} mm, cells of {s.cell:g} mm "
            f"split down to {s.min_cell:g} mm, start {s.start[0]:g}..{s.start[1]:g} mm, "
            f"{len(s.phases)} scan phases, {esc(uncertainty_text(s))}; {cert.analysed} cells "
            f"analysed in {cert.seconds:.1f} s; {100 * cert.decided_fraction():.2f} % of the "
            "area decided.</p>"
            f'<table class="counts"><thead><tr><th>verdict</th><th>cells</th><th>area</th>'
            f"</tr></thead><tbody>{rows}</tbody></table>"
            + _img(review.certificate_map)
            + (f"<p>Undecided and violated cells:</p><ul>{items}</ul>{more}" if items else ""))


def _coverage(review: Review) -> str:
    cov = review.coverage
    results = review.report.results
    c = classify(cov, results)
    runs = "; ".join(f"{s}: {cov.runs.get(s, 0)} runs, {cov.ticks.get(s, 0):,} controller ticks"
                     for s in SOURCES)
    head = "".join(f"<th scope=\"col\">fired by {s}</th>" for s in SOURCES)
    trows = []
    crows = []
    for tc in cov.transitions:
        st = transition_status(tc, results)
        fired = "".join(f"<td>{tc.fired.get(s, 0)}</td>" for s in SOURCES)
        trows.append(f'<tr><td><a href="#L{tc.line}"><code>{esc(tc.id)}</code></a></td>'
                     f"<td>{esc(tc.source)} → {esc(tc.target)}</td>{fired}"
                     f'<td class="cov-{st.kind}">{esc(st.text)}</td></tr>')
        for cc in tc.comparisons:
            cells = []
            for outcome in (True, False):
                cs = comparison_status(tc, cc, outcome, results)
                cells.append(f'<td class="cov-{cs.kind}">{esc(cs.text)}</td>')
            crows.append(f'<tr><td><a href="#L{cc.line}"><code>{esc(tc.id)}</code></a></td>'
                         f"<td><code>{esc(cc.text)}</code></td>{''.join(cells)}</tr>")
    return (
        '<section id="coverage" aria-labelledby="h-coverage"><h2 id="h-coverage">Coverage</h2>'
        f"<p>What the simulations exercised ({esc(runs)}): the closed-loop search of the "
        "checks, run by a reference engine that records its ticks, and the coarse sweep, watched "
        "tick by tick in the batch kernel. A comparison's outcome is counted on the ticks where "
        "its guard was tried (the machine in the source state, no transition of higher priority "
        "fired, every input read had a reading), each comparison evaluated on its own. What no "
        "simulation exercised is matched with the z3 results: proved unreachable or dead, or "
        "neither.</p>"
        f"<p><strong>Transitions</strong>: {c['transitions_exercised']} of {c['transitions']} "
        f"fired in a simulation, {c['transitions_z3']} proved unreachable or dead by z3, "
        f"{c['transitions_neither']} neither. <strong>Comparison outcomes</strong>: "
        f"{c['outcomes_exercised']} of {c['outcomes']} seen, {c['outcomes_z3']} settled by z3, "
        f"{c['outcomes_neither']} neither.</p>"
        '<h3 id="coverage-transitions">Transitions</h3>'
        f'<table><tr><th scope="col">transition</th><th scope="col">states</th>{head}'
        f'<th scope="col">status</th></tr>{"".join(trows)}</table>'
        '<h3 id="coverage-comparisons">Comparisons in guards</h3>'
        '<table><tr><th scope="col">transition</th><th scope="col">comparison</th>'
        '<th scope="col">true</th><th scope="col">false</th></tr>'
        f'{"".join(crows) or "<tr><td colspan=4>no comparisons</td></tr>"}</table></section>')


def _reproduction(review: Review) -> str:
    items = [f"<li>{esc(what)}:{_cmd(cmd)}</li>" for what, cmd in review.commands.items()]
    results = review.report.results
    for k, r in enumerate(results):
        for fig in review.figures.get(r.id, []):
            if fig.command:
                items.append(f'<li>{esc(fig.title)} of <a href="#{slug(k, r.id)}"><code>'
                             f"{esc(r.id)}</code></a>:{_cmd(fig.command)}</li>")
    return ('<section id="reproduction" aria-labelledby="h-reproduction">'
            '<h2 id="h-reproduction">Reproduction</h2>'
            "<p>Every random choice has a seed and every budget counts simulations or solver "
            "resource units, not seconds: these commands give the same verdicts and figures "
            "on any machine (the time and the machine in the header aside).</p>"
            f"<ul>{''.join(items)}</ul></section>")


def to_html(review: Review) -> str:
    """The review as one self-contained HTML document (see the module docstring)."""
    lines = review.source.splitlines()
    v = review.report.verdict
    title = f"baliza review: {review.table.id} — {v.value.upper()} (exit {review.exit_code})"
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f'<meta http-equiv="Content-Security-Policy" content="{CSP}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        '<link rel="icon" href="data:,">'
        f"<title>{esc(title)}</title><style>{_css()}</style></head><body>"
        + _header(review) + _nav() + "<main>"
        + _traceability(review) + _listing(review, lines) + _results(review, lines)
        + _diagram(review) + _map(review) + _coverage(review) + _reproduction(review)
        + f"</main><script>{_SCRIPT}</script></body></html>\n")


def write_html(review: Review, path: str | Path) -> Path:
    """Write :func:`to_html` of ``review`` to ``path`` (UTF-8); returns the path."""
    out = Path(path)
    out.write_text(to_html(review), encoding="utf-8")
    return out


__all__ = ["BANNER", "COLOURS", "CSP", "esc", "slug", "step_table", "to_html", "write_html"]
