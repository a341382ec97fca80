"""``python -m xpress_slam``: the command line, as ``xpress-slam``."""

from .cli.app import run

if __name__ == "__main__":
    run()
