"""Math helpers, one file per concern: input checks, per-dtype tolerances,
vectorised trigonometry, safe-gradient and series helpers. Imports nothing from jaxrot.
"""
