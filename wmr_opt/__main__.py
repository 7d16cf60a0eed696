"""``python -m wmr_opt`` runs the ``wmr-opt`` command."""

from wmr_opt.cli import main

if __name__ == "__main__":
    main()
