"""dtof-studio command line: a thin dispatcher over the library packages.

The packages (`scenes`, `studio`, `sensors`, `trainer`) hold all behaviour; this package only
parses arguments and calls them, importing a subcommand's module when that subcommand runs so
that `dtof render` never loads torch and `dtof train` never loads bpy.
"""
