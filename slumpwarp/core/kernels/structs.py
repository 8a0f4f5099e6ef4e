"""The two structs every kernel takes: ``Members`` (per-member arrays) and ``StepConstants``
(scalars shared by the members of a solve)."""

from __future__ import annotations

import warp as wp


@wp.struct
class Members:
    """Per-member parameters, clocks and bookkeeping; every array has shape (member,)."""

    # inputs (MemberParameters and the initial state)
    gravity_term: wp.array(dtype=wp.float64)  # slope term S_g of the momentum equation
    friction_term: wp.array(dtype=wp.float64)  # friction number F of a uniform bed
    n_cells: wp.array(dtype=wp.int32)  # cells between the back wall and the chute end
    t_max: wp.array(dtype=wp.float64)  # time limit
    lock_mass: wp.array(dtype=wp.float64)  # initial mass (the lock's, collapsing or not)
    # clock and status
    t: wp.array(dtype=wp.float64)  # time at the start of the step in progress
    dt: wp.array(dtype=wp.float64)  # the step in progress (CFL, not past t_max)
    step: wp.array(dtype=wp.int32)  # steps taken
    status: wp.array(dtype=wp.int32)  # status.Status
    reason: wp.array(dtype=wp.int32)  # status.Reason
    wet_end: wp.array(dtype=wp.int32)  # index of the last cell deeper than h_dry
    mass_out: wp.array(dtype=wp.float64)  # mass that has left through the open ends
    outflow_step: wp.array(dtype=wp.float64)  # mass out this step (stage-one flux until stage two)
    outflow_back_step: wp.array(dtype=wp.float64)  # the same through an open back x = 0
    mass_inflow: wp.array(dtype=wp.float64)  # mass that has come in through the inflow at x = 0
    # snapshot cursor
    next_snapshot: wp.array(dtype=wp.int32)  # index of the next snapshot time to record
    crossing: wp.array(dtype=wp.int32)  # 1 while the step in progress passes a snapshot time
    snapshot_pending: wp.array(dtype=wp.int32)  # first snapshot the last step passed, or -1
    t_step_start: wp.array(dtype=wp.float64)  # start of the last step that passed a snapshot
    # rest and wall records
    was_at_rest: wp.array(dtype=wp.int32)  # 1: every cell was exactly at rest after the last step
    rest_since: wp.array(dtype=wp.float64)  # since when
    wall_moving: wp.array(dtype=wp.int32)  # did the back-wall cell change in the last step
    wall_changed: wp.array(dtype=wp.int32)  # did the back-wall cell's h or q change this step
    wall_discharge: wp.array(dtype=wp.float64)  # the back-wall cell's q at the end of this step
    wall_discharge_last: wp.array(dtype=wp.float64)  # ... at the end of the step before
    wall_discharge_rate: wp.array(dtype=wp.float64)  # its dq/dt over the step before
    wall_rest_time: wp.array(dtype=wp.float64)  # when the last step that changed it left it at rest
    t_wall_arrest: wp.array(dtype=wp.float64)  # wall_rest_time once a step leaves it unchanged (NaN: none)
    t_stop: wp.array(dtype=wp.float64)  # time the whole layer came to rest (NaN: not yet)
    t_bulk_stop: wp.array(dtype=wp.float64)  # end of the last step with some |q| > stop_discharge (0: none)
    depth_changed: wp.array(dtype=wp.int32)  # per step: did any cell's depth change
    depth_steady_since: wp.array(dtype=wp.float64)  # end of the last step that changed a depth
    # reductions over the cells of the step in progress
    speed_next: wp.array(dtype=wp.float64)  # largest wave speed (the next dt's CFL speed)
    q_abs_max: wp.array(dtype=wp.float64)  # largest |q|
    h_min: wp.array(dtype=wp.float64)  # smallest negative or non-finite depth (0: none)
    wet_next: wp.array(dtype=wp.int32)  # last cell deeper than h_dry
    # closure parameters (rheology.ClosureParameters), shape (member,)
    static_increment: wp.array(dtype=wp.float64)  # S (tan delta_s - tan delta) or S (mu_3 - mu_1)
    friction_increment: wp.array(dtype=wp.float64)  # S (mu_2 - mu_s) or S (mu_2 - mu_1)
    inertial_scale: wp.array(dtype=wp.float64)  # (d / h0) (K cos theta)^(1/2)
    inertial_number_0: wp.array(dtype=wp.float64)  # I0 of mu(I)
    froude_scale: wp.array(dtype=wp.float64)  # K^(1/2)
    flow_rule_beta: wp.array(dtype=wp.float64)  # beta of the Pouliquen flow rule
    stop_length: wp.array(dtype=wp.float64)  # L / h0
    hysteresis_exponent: wp.array(dtype=wp.float64)  # kappa of the hysteresis law
    flow_rule_offset: wp.array(dtype=wp.float64)  # Gamma of the flow rule Fr = beta h / h_stop - Gamma
    transition_froude: wp.array(dtype=wp.float64)  # beta_*: intermediate meets dynamic (hysteresis)
    collapse_time: wp.array(dtype=wp.float64)  # initial collapse t_c (0: dam break)
    hold_until: wp.array(dtype=wp.float64)  # no arrest before (collapse source, slip events)
    viscosity: wp.array(dtype=wp.float64)  # nu of the viscous term, lock units (0: inviscid)
    # the viscous step's rows (kernels.viscosity: depth, driven momentum, friction threshold, ...),
    # (member, VISCOUS_ROWS, cell); (member, 1, 1) unless StepConstants.viscous
    viscous_work: wp.array3d(dtype=wp.float64)
    # bed friction: increment of the friction number per cell (unused when
    # StepConstants.has_field == 0) and slip events
    friction_field: wp.array2d(dtype=wp.float64)  # (member, cell) or (member, 1)
    slip_events: wp.array2d(dtype=wp.float64)  # (member, SLIP_VALUES * events)
    # causality at resting/moving faces (kernels.causality); cell arrays (member, cell)
    moving_since: wp.array2d(dtype=wp.float64)  # start of the cell's motion (NOT_MOVING: none)
    start_depth: wp.array2d(dtype=wp.float64)  # the cell's depth at that start
    crossing_time: wp.array2d(dtype=wp.float64)  # per step (stage one): when it has crossed
    depth_before: wp.array2d(dtype=wp.float64)  # per step (stage one): start_depth or the depth
    # refailure bookkeeping (StepConstants.track_refailure); cell arrays (member, cell)
    cell_state: wp.array2d(dtype=wp.int32)  # CELL_UNTOUCHED ... CELL_REMOBILISED
    rest_start: wp.array2d(dtype=wp.float64)  # when the cell last came to rest
    remob_new: wp.array(dtype=wp.int32)  # per step: cells remobilised this step
    remob_new_min: wp.array(dtype=wp.int32)  # per step: their extent (NO_CELL, -1: none)
    remob_new_max: wp.array(dtype=wp.int32)  # per step: (the last of them)
    remob_moving: wp.array(dtype=wp.int32)  # per step: remobilised cells still moving
    front_next: wp.array(dtype=wp.int32)  # per step: last cell deeper than runout_threshold
    moving_end: wp.array(dtype=wp.int32)  # per step: last wet cell (h > h_dry) that moves
    refailure_count: wp.array(dtype=wp.int32)  # events after the front's first arrest
    surge_count: wp.array(dtype=wp.int32)  # events before it
    in_refailure: wp.array(dtype=wp.int32)  # NO_EVENT, REFAILURE_EVENT or SURGE_EVENT
    t_refailure: wp.array(dtype=wp.float64)  # start of the first event
    refailure_start_cell: wp.array(dtype=wp.int32)  # where it started (first cell remobilised)
    refailure_min_cell: wp.array(dtype=wp.int32)  # extent of every remobilised cell
    refailure_max_cell: wp.array(dtype=wp.int32)  # (the last of them)
    t_refailure_end: wp.array(dtype=wp.float64)  # end of the last event
    front_rest_cell: wp.array(dtype=wp.int32)  # front cell while it is at rest, else -1
    front_rest_since: wp.array(dtype=wp.float64)  # since when
    front_arrest_cell: wp.array(dtype=wp.int32)  # front cell at its first arrest, -1 before
    t_front_arrest: wp.array(dtype=wp.float64)  # start of that rest (NaN before)


@wp.struct
class StepConstants:
    """Scalars shared by all members of a solve (dimensionless)."""

    dx: wp.float64
    cfl: wp.float64
    h_dry: wp.float64
    max_steps: wp.int32
    velocity_blowup: wp.float64
    axisymmetric: wp.int32  # 0: planar slump; 1: radial slump over a horizontal plane (eq. 2.21)
    n_snapshots: wp.int32
    snapshot_times: wp.array(dtype=wp.float64)  # sorted, > 0
    friction_law: wp.int32  # LAW_*
    shape_factor: wp.float64  # beta of int u^2 dz = beta u^2 h (1: plug flow)
    limiter_theta: wp.float64  # generalized minmod parameter (1: minmod), physics.limited_slope
    causality: wp.int32  # 1: kernels.causality shields resting cells (Numerics.causality)
    has_field: wp.int32  # 1: add Members.friction_field to every cell's friction number
    n_slip_max: wp.int32  # slip events per member (columns of slip_events / SLIP_VALUES)
    track_refailure: wp.int32
    refailure_min_rest: wp.float64
    refailure_min_discharge: wp.float64  # |q| above which a cell moves for the refailure records
    runout_threshold: wp.float64
    stop_discharge: wp.float64  # |q| above which a cell counts as moving for t_bulk_stop (Numerics)
    collapse_cells: wp.int32  # cells of the lock fed by the collapse source
    mu_i_cutoff: wp.float64  # I / (I0 + I) below which mu(I) = mu_s (see physics.mu_i_friction)
    steady_depth_time: wp.float64  # no depth change for this long: arrested (0: off)
    steady_depth_rate: wp.float64  # a depth change slower than this is no change, for it
    viscous: wp.int32  # 1: some member has Members.viscosity > 0 (kernels.viscosity runs)
    round_off: wp.float64  # machine epsilon of the solver's precision (kernels.viscosity)
    # boundaries (core/boundaries.py): BOUNDARY_* codes of x = 0 and of the chute end, and the
    # inflow's state at x = 0 while t < inflow_until (inf: for ever)
    left_boundary: wp.int32
    right_boundary: wp.int32
    inflow_depth: wp.float64
    inflow_discharge: wp.float64  # inflow_depth * its velocity: the mass flux through x = 0
    inflow_until: wp.float64
