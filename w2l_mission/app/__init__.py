"""The application layer: each job of the command line as a function that takes plain values and returns a
named result, with no argument parsing and no printing (docs/DESIGN.md, "Architecture").

`commands/` parses the arguments, calls a job here and prints what it returns; a test or a notebook calls the
same job and reads the result.
"""
