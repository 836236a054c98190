"""Code generation: CasADi graphs rewritten, scheduled, compiled to C and run (no robots here)."""
