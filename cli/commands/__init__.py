"""The commands of ``baliza``, one module per command.

Each module has ``add_parser(subparsers)`` and a function that returns the exit
code; :data:`baliza.main.COMMAND_MODULES` lists them. What several commands share:
:mod:`._options` (checks of option values, before any work), :mod:`._judging`
(``check`` and ``verify``) and :mod:`._closedloop` (``sim``, ``manual``, ``drive``).
May import anything of baliza.
"""
