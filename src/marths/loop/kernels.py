"""The executive's two numba kernels, one call per step each: the interlocks that look at the step's arrays
(velocity, force, tracking error, stuck sensors) and one sample of the ramp that brings the commands to rest.
"""

import math

from numba import njit

from .states import FORCE, STUCK, TRACKING, VELOCITY


@njit(cache=True)
def check_readings(q, q_prev, v_dt, tau, f_cap, y, r, e_lim, tracking, s, s_prev, stuck, stuck_n, move_eps):
    """One step of the kernel interlocks; returns code * 10000 + channel of the first one tripped, or -1.

    velocity: |q - q_prev| > v_max dt; force: |tau| > capacity; tracking (when ``tracking``): |y - r| > e_lim;
    stuck sensor: a reading exactly equal to the previous one for ``stuck_n`` consecutive steps while some command
    moves more than ``move_eps``. ``stuck`` (per sensor) counts, ``s_prev`` is updated here.
    """
    out = -1
    moving = False
    for i in range(q.shape[0]):
        d = abs(q[i] - q_prev[i])
        if d > move_eps:
            moving = True
        if out < 0 and d > v_dt[i]:
            out = VELOCITY * 10000 + i
    for i in range(tau.shape[0]):
        if out < 0 and abs(tau[i]) > f_cap[i]:
            out = FORCE * 10000 + i
    if tracking:
        for i in range(y.shape[0]):
            if out < 0 and abs(y[i] - r[i]) > e_lim[i]:
                out = TRACKING * 10000 + i
    for i in range(s.shape[0]):
        if moving and s[i] == s_prev[i]:
            stuck[i] += 1
        else:
            stuck[i] = 0
        s_prev[i] = s[i]
        if out < 0 and stuck_n > 0 and stuck[i] >= stuck_n:
            out = STUCK * 10000 + i
    return out


@njit(cache=True)
def ramp_step(q, v, target, to_target, rate, accel, dt, lo, hi):
    """One sample of the ramp: rate-limit the command velocity ``v`` to ``rate`` and bring it to zero (hold) or to
    the profile that stops at ``target`` (``to_target``) with at most ``accel``; ``q`` advances by v dt, clipped to
    [lo, hi]. Returns True when every actuator is at rest (and at the target when ``to_target``)."""
    done = True
    for i in range(q.shape[0]):
        vi = v[i]
        if vi > rate[i]:
            vi = rate[i]
        elif vi < -rate[i]:
            vi = -rate[i]
        if to_target:
            e = target[i] - q[i]
            vd = math.sqrt(2.0 * accel[i] * abs(e))
            if vd > rate[i]:
                vd = rate[i]
            if vd > abs(e) / dt:          # the last sample lands on the target
                vd = abs(e) / dt
            if e < 0.0:
                vd = -vd
        else:
            vd = 0.0
        dv = vd - vi
        a = accel[i] * dt
        if dv > a:
            dv = a
        elif dv < -a:
            dv = -a
        vi += dv
        qi = q[i] + vi * dt
        if qi > hi[i]:
            qi = hi[i]
            vi = 0.0
        elif qi < lo[i]:
            qi = lo[i]
            vi = 0.0
        q[i] = qi
        v[i] = vi
        if abs(vi) > 1e-9 or (to_target and abs(target[i] - qi) > 1e-9):
            done = False
    return done
