"""One module per `rehab-studio` subcommand; each defines `register(subparsers)`."""
