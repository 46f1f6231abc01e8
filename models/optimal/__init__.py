"""Optimal mode switching (thesis chapter VI): a switched system's cost and its gradient by the
costate (:mod:`models.optimal.switched`), one actuator's PE -> HSRE stroke
(:mod:`models.optimal.stroke`), two actuators on one pump (:mod:`models.optimal.two_actuators`) and
the SLSQP optimisation with the mode capability constraint (:mod:`models.optimal.optimize`).
Derivation and measured numbers: docs/optimal_switching.md."""
