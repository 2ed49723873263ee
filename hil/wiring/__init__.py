"""Config -> port or emulator -> joint group -> controller: the one public way to build a run."""
