"""Tracking indices of a hybrid test (thesis Section 7.5)."""

from .tracking import crosstalk_peak, npae, nrmse, rms_error, tracking_indices, tracking_summary

__all__ = ["npae", "nrmse", "rms_error", "crosstalk_peak", "tracking_summary", "tracking_indices"]
