"""MAP reconstruction from markers: marker sets and their synthesis (`markers`,
`physical_markers`), the energy (`energy`), the offline reconstructor (`reconstructor`), the
solvers (`solvers.gauss_newton`, `solvers.lbfgs`), live streaming (`stream`) and marker
calibration (`calibration`)."""
