"""The ``pin-dem`` command, all in one place: the parser and the error handling
(:mod:`.main`), and one module per command family (run, campaign, studies, viz, tune).
Nothing else in the package parses arguments, except ``pin-dem bench``'s own section list."""
