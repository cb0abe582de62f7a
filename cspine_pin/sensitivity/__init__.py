"""Sensitivity of the loads to every model parameter (thesis §4.2.5, Figures 4.12-4.13).

* :mod:`.parameters`: the named parameter vector of a subject's model and the model rebuilt from any value of it;
* :mod:`.local`: the local coefficients (eq 4.1) of the hold's median loads, by differentiating through the frame
  problem (analytic path derivatives, exact tissue-law partials, the KKT conditions' adjoint);
* :mod:`.reference`: the thesis's method, central differences of the whole ``run_trial``, on Dask;
* :mod:`.sobol`: global Sobol indices (SALib, Saltelli sampling) over parameter groups, on Dask;
* :mod:`.study`: the analyses of trials or a manifest, the ``sensitivity.nc`` dataset, its table and figures.
"""

from .parameters import ParameterTable, Perturber, parameter_table

__all__ = ["ParameterTable", "Perturber", "parameter_table"]
