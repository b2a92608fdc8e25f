"""Connections to other processes and machines: the OpenFresco site protocol (openfresco), the network plant (udp)."""
