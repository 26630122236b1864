"""The bottom layer: the machine model, the errors and the paper's published figures.

* ``machine.model``   the machine description (TOML) as validated, frozen dataclasses
* ``machine.fields``  typed, path-aware reading of TOML tables: the one validator of machine values
* ``machine.errors``  the error types every layer raises for bad input
* ``machine.paper``   the numbers Yeh & Sun (2013) publish, the known answers of tests and reports
* ``machine.version`` the software version recorded in logs and design documents

Everything else imports from here; nothing here imports from another motioncard package.
"""
