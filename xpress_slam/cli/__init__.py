"""The ``xpress-slam`` command line: parses arguments, calls the library, prints tables."""
