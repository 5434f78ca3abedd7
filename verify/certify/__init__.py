"""``baliza certify``: verdicts proved for every run of every cell of (d, p).

:mod:`.geometry` encloses what the simulator computes (an exact-arc step, a laser
reading, a contact) over interval poses; :mod:`.reach` runs the table's own
expressions in the interval backend (:mod:`rules.interval`) tick by tick over
lanes of cells; :mod:`.cells` turns what may happen into verdicts, splits what
is undecided and tries it in the reference simulator; :mod:`.report` and
:mod:`.plot` show the certificate.
"""
