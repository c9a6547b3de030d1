"""The users' tools: the convention detective, the command line and interop."""
