"""A consensus law with a PD position loop: the tutorial's law (docs/laws.md).

Each UAV shares its beta = p - Delta and beta-dot, and accelerates its beta towards its
in-neighbours' (second-order consensus, with damping of its own velocity):

    beta-ddot_i = k_p sum_j a_ij (beta_j - beta_i) + k_d sum_j a_ij (beta-dot_j - beta-dot_i) - c beta-dot_i

then flies that acceleration (plus its offset's) as thrust and attitude set-points for the
vehicle's own attitude controller. It knows nothing of the box.
"""

from __future__ import annotations

from corral.laws.base import Law
from corral.messages import Share
from corral.rotation import euler_from_quat


class PdConsensus(Law):
    """Second-order consensus of beta with a PD position loop, in attitude mode."""

    CONTROL = {"mode": "attitude", "tracking": "agent"}  # what it needs of [control] (corral compare sets it)

    K_P = 1.0  # consensus of position, 1/s^2 per unit weight
    K_D = 1.5  # consensus of velocity, 1/s per unit weight
    DAMPING = 1.5  # of the own velocity, 1/s: the swarm comes to rest where it agrees

    def share(self, state):
        beta = self.beta(state)
        yaw = euler_from_quat(state.quat_wxyz)[2]
        return Share(state.tick, state.t_s, beta.value, beta.rate, yaw, 0.0)

    def command(self, state, shares):
        beta = self.beta(state)
        own = Share(state.tick, state.t_s, beta.value, beta.rate, 0.0, 0.0)
        terms = self.consensus(own, shares)  # sums of a_ij (x_j - x_i), after W-MSR with [resilience] f
        accel = tuple(
            self.K_P * terms.value[k] + self.K_D * terms.rate[k] - self.DAMPING * beta.rate[k] + beta.offset_accel[k]
            for k in range(3)
        )
        return self.attitude(state, accel, yaw_d_rad=0.0)
