"""Connections to other processes and machines: the OpenFresco site protocol (openfresco) and the network plant
(udp: the client; wire: its UDP message; server: the target; options: ``[plant.network]``)."""
