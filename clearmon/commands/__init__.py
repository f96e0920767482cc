"""One module per ``clearmon`` subcommand: ``NAME``, ``HELP``, ``add_arguments``, ``run``.

Modules here parse arguments and call typed functions elsewhere; they hold no logic of their
own. Shared flag groups (transport, machine) live in :mod:`clearmon.commands._common`.
"""
