"""Ahead-of-time compilation: the builder of the native module
(:mod:`~autopilot.aot.native`).  The top layer: it imports what it compiles; nothing
imports it."""
