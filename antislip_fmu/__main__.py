"""``python -m antislip_fmu``: the ``antislip`` command (:func:`antislip_fmu.cli.console_main`)."""

from .cli import console_main

if __name__ == "__main__":
    console_main()
