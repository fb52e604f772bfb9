"""One module per `cyclist-state` subcommand: add_arguments(parser) and run(args) -> int."""
