"""The command-line programs (console scripts iris-*, and scripts/*.py in a checkout): argument
parsing, one-line errors, exit statuses."""
