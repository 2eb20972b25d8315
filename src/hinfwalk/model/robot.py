"""The former path of :mod:`hinfwalk.model.contact_robot` (``Contact``, ``ContactRobot``)."""

from hinfwalk.model.contact_robot import Contact, ContactRobot

__all__ = ["Contact", "ContactRobot"]
