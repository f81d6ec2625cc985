"""The commands that serve people rather than run the twin: ``twin info`` / ``twin recover``
(info), ``twin check`` (check), ``twin catenary`` (catenary), ``twin mavlink`` (mavlink)."""
