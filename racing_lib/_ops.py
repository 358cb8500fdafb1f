"""One spelling of the elementary functions for floats, numpy arrays and CasADi values.

The model equations (Eq. 1, Eq. 2, the drafting factor) are written once against this
namespace; :func:`ops_for` hands back CasADi's functions when any argument is a CasADi
value and numpy's otherwise, so the same source serves the NLPs and the plots.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import casadi as ca
import numpy as np

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)

CASADI_OPS = SimpleNamespace(
    sin=ca.sin,
    cos=ca.cos,
    tan=ca.tan,
    atan=ca.atan,
    atan2=ca.atan2,
    sqrt=ca.sqrt,
    exp=ca.exp,
    tanh=ca.tanh,
    abs=ca.fabs,
    sign=ca.sign,
    fmin=ca.fmin,
    fmax=ca.fmax,
    where=ca.if_else,
)

NUMPY_OPS = SimpleNamespace(
    sin=np.sin,
    cos=np.cos,
    tan=np.tan,
    atan=np.arctan,
    atan2=np.arctan2,
    sqrt=np.sqrt,
    exp=np.exp,
    tanh=np.tanh,
    abs=np.abs,
    sign=np.sign,
    fmin=np.minimum,
    fmax=np.maximum,
    where=np.where,
)


def is_casadi(value: Any) -> bool:
    """True when ``value`` is a CasADi SX, MX or DM."""
    return isinstance(value, _CASADI_TYPES)


def ops_for(*values: Any) -> SimpleNamespace:
    """The function namespace that fits ``values`` (CasADi if any of them is symbolic)."""
    return CASADI_OPS if any(is_casadi(v) for v in values) else NUMPY_OPS
