"""``[[variant]]`` tables: the rheology shared by a variant's members (``VariantSpec``)."""

from __future__ import annotations

from dataclasses import dataclass

from ..core.parameters import ParameterError
from ..core.rheology import FRICTION_LAW_CODES, Rheology
from ..core.viscosity import VISCOSITY_FORMS
from .closure_spec import _RATE_LAWS, CLOSURE_INPUTS, _parse_closure
from .distributions import check_keys as _check_keys
from .distributions import number as _number
from .distributions import suggest as _suggest

@dataclass(frozen=True)
class ViscositySpec:
    """A variant's viscosity closure (core/viscosity.py): ``form`` "none" (inviscid, the
    default), "constant" (``nu`` [m^(3/2)/s], the same for every member, made dimensionless per
    member by viscosity_scale) or "gray_edwards" (from each member's slope and its h_stop law's
    delta_1, delta_2, flow_rule_beta and L = stop_length_factor d; laws pouliquen, hysteresis)."""

    form: str = "none"
    nu: float | None = None


@dataclass(frozen=True)
class VariantSpec:
    """One ``[[variant]]``: a Rheology shared by its members (every case runs once per
    variant), its closure inputs, and ``t_max_factor`` times the default time limit."""

    name: str
    rheology: Rheology
    t_max_factor: float
    closure: dict  # CLOSURE_INPUTS key -> Distribution
    viscosity: ViscositySpec = ViscositySpec()


DEFAULT_VARIANT = VariantSpec("default", Rheology(), 1.0, {})



VARIANT_KEYS = ("name", "law", "shape_factor", "refailure_min_rest", "refailure_min_discharge", "mu_i_cutoff",
                "steady_depth_rate", "t_max_factor", "viscosity", "viscosity_nu") + tuple(CLOSURE_INPUTS)


def _parse_viscosity(where: str, table: dict, law: str) -> ViscositySpec:
    """The variant's ``viscosity`` (a form) and ``viscosity_nu`` (the constant form's nu,
    m^(3/2)/s, a number), checked."""
    form = table.get("viscosity", "none")
    if not isinstance(form, str) or form not in VISCOSITY_FORMS:
        raise ParameterError(f"{where}viscosity = {form!r} is unknown; allowed: {', '.join(VISCOSITY_FORMS)}")
    nu = table.get("viscosity_nu")
    if form == "constant":
        if nu is None:
            raise ParameterError(f"{where}viscosity = 'constant' needs viscosity_nu (nu in m^(3/2)/s, >= 0)")
        if isinstance(nu, dict):
            raise ParameterError(f"{where}viscosity_nu must be a number (one per variant; use one variant "
                                 "per value)")
        nu = _number(where + "viscosity_nu", nu)
        if nu < 0:
            raise ParameterError(f"{where}viscosity_nu = {nu:g} is outside the allowed range [0, inf) m^(3/2)/s")
        return ViscositySpec("constant", nu)
    if nu is not None:
        raise ParameterError(f"{where}viscosity_nu applies only with viscosity = 'constant' (viscosity is "
                             f"{form!r})")
    if form == "gray_edwards" and law not in _RATE_LAWS:
        raise ParameterError(f"{where}viscosity = 'gray_edwards' needs law = {' or '.join(map(repr, _RATE_LAWS))} "
                             f"(its nu comes from their delta_1_deg, delta_2_deg, flow_rule_beta, "
                             f"stop_length_factor, diameter_um; law is {law!r}); use viscosity = 'constant'")
    return ViscositySpec(form)


def _parse_variants(raw) -> tuple[VariantSpec, ...]:
    if not isinstance(raw, list) or not raw or not all(isinstance(v, dict) for v in raw):
        raise ParameterError("variant must be one or more [[variant]] tables")
    out = []
    for i, table in enumerate(raw):
        where = f"variant[{i}]."
        _check_keys(where, table, VARIANT_KEYS)
        name = table.get("name", table.get("law", "coulomb"))
        if not isinstance(name, str) or not name.strip():
            raise ParameterError(f"{where}name = {name!r} must be a non-empty string")
        law = table.get("law", "coulomb")
        if not isinstance(law, str) or law not in FRICTION_LAW_CODES:
            raise ParameterError(f"{where}law = {law!r} is unknown{_suggest(str(law), FRICTION_LAW_CODES)}")
        rheology_args = {"law": law}
        for key in ("shape_factor", "refailure_min_rest", "refailure_min_discharge", "mu_i_cutoff",
                    "steady_depth_rate"):
            if key in table:
                if isinstance(table[key], dict):
                    raise ParameterError(f"{where}{key} must be a number (it is shared by every member of "
                                         "a solve; use one variant per value)")
                rheology_args[key] = _number(where + key, table[key])
        try:
            rheology = Rheology(**rheology_args)
        except ParameterError as err:
            raise ParameterError(f"{where}{err}") from None
        factor = _number(where + "t_max_factor", table.get("t_max_factor", 1.0))
        if factor <= 0:
            raise ParameterError(f"{where}t_max_factor = {factor:g} is outside the allowed range (0, inf)")
        closure = _parse_closure(where, table, law)
        out.append(VariantSpec(name=name, rheology=rheology, t_max_factor=factor, closure=closure,
                               viscosity=_parse_viscosity(where, table, law)))
    names = [v.name for v in out]
    for n in names:
        if names.count(n) > 1:
            raise ParameterError(f"variant name = {n!r} is used by {names.count(n)} variants; names must be unique")
    return tuple(out)
