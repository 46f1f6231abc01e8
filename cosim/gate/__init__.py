"""The controller gate: what a vendor's controller FMU must satisfy before it is compared.

:mod:`cosim.gate.contract` (the controller contract as data, ``check_contract``,
``controller_parameters``), :mod:`cosim.gate.check` (``python -m cosim
check-controller``: validation, contract, smoke runs); the comparison gate
(matrix, rules, isolated runs, reports) lives beside them.  Nothing is imported
here, so that ``import cosim.gate.contract`` stays light.
"""
