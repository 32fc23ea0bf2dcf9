"""Pure control laws of cocarry (no I/O): wrench pipeline, admittance, reference generator, ACI,
whole-body QP and safety monitor."""
