"""motionprior: statistical human-motion priors and MAP full-body reconstruction from markers."""

__version__ = "0.1.0"
