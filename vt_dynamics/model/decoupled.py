"""
The decoupled sets' force FRFs in real arithmetic: the inner loop of :func:`sigma_q_sweep`.

Split out of :mod:`vt_dynamics.model.frequency` (which imports both classes, so they are still
reachable there) to keep each module under the project's 500-line limit.
"""

import numpy as np

from vt_dynamics.model.assembly import EXCITATION_MODES
from vt_dynamics.model.state_space import continuous_state_space


class _DecoupledSetResponse:
    """
    FRF of one decoupled 8-DOF set from its two excitation modes to the four wheel forces.

    The set's input matrix is (modal input, 8 x 2) x (its two excitation rows of (33)-(34)) and
    its force matrix is (axle map, 4 x 2) x (the two contact deflections, 2 x 8), so the modal
    products run with an inner dimension of 2 and the axle map comes last.

    The state matrix is real, so its poles come in conjugate pairs with conjugate residues R,
    R*. Each pair is summed as one real second-order term,
    ``R/(s - l) + R*/(s - l*) = (N0 + s N1) / (s^2 - 2 Re(l) s + |l|^2)`` with real
    ``N0 = -2 Re(R l*)`` and ``N1 = 2 Re(R)``, evaluated in real arithmetic with frequency
    along the rows: numpy's complex division costs about ten times its real operations here,
    and broadcasting a per-pair constant across a contiguous row is the fast direction. A set
    with a real (over-damped) pole uses the plain modal sum.
    """

    def __init__(self, system, excitation_rows, pair_form=True):
        n = system.n_dof
        state_space = continuous_state_space(system=system)
        # EXCITATION_MODES rows are orthogonal with squared norm 1/4: X^+ = 4 X^T.
        modal_input = system.input_matrix @ (4.0 * EXCITATION_MODES[excitation_rows].T)
        axle_map = np.sign(system.force_matrix[:, 4:6])
        k_h = abs(system.force_matrix[0, 4])
        deflection = np.zeros((2, 2 * n))
        deflection[0, [4, 6]] = deflection[1, [5, 7]] = (k_h, -k_h)
        b2 = np.zeros((2 * n, 2))
        b2[n:] = np.linalg.solve(system.mass, modal_input)
        poles, vectors = np.linalg.eig(state_space.a)
        self.poles = poles
        self.left = np.linalg.solve(vectors, b2.astype(complex))
        self.right = deflection @ vectors
        self.axle_map = axle_map
        upper = np.flatnonzero(poles.imag > 0.0)
        self.pair_form = bool(pair_form) and 2 * upper.size == poles.size
        if self.pair_form:
            pole = poles[upper]
            # Residues to the four forces, (pairs, 4 forces, 2 excitation modes).
            residues = np.einsum('fo,op,pi->pfi', axle_map, self.right[:, upper],
                                 self.left[upper])
            self._abs_squared = (np.abs(pole) ** 2)[:, None]
            self._minus_twice_real = (-2.0 * pole.real)[:, None]
            n0 = (-2.0 * (residues * np.conj(pole)[:, None, None]).real).reshape(upper.size, 8)
            n1 = (2.0 * residues.real).reshape(upper.size, 8)
            # Rows: (force, mode) as 2 f + i; columns: the pairs' terms (see response_parts).
            self._numerators_real = np.ascontiguousarray(np.concatenate([n0, n1]).T)
            self._numerators_imag = np.ascontiguousarray(np.concatenate([-n0, n1]).T)

    @property
    def pairs(self):
        """Return how many conjugate pole pairs the set has (pair form only)."""
        return self._abs_squared.shape[0]

    def response(self, omega, excitation):
        """Return the set's forces [N/m], shape (n_freq, 4), for its excitation (n_freq, 2)."""
        if not self.pair_form:
            resolvent = 1.0 / (1j * omega[:, None] - self.poles[None, :])
            return (((excitation @ self.left.T) * resolvent) @ self.right.T) @ self.axle_map.T
        omega = np.ascontiguousarray(omega, dtype=float)
        excitation = np.asarray(excitation)
        real = np.zeros((4, omega.size))
        imag = np.zeros((4, omega.size))
        self.add_response(omega, omega * omega, np.ascontiguousarray(excitation.real.T),
                          np.ascontiguousarray(excitation.imag.T), real, imag)
        return (real + 1j * imag).T

    def add_response(self, omega, omega_squared, excitation_real, excitation_imag, real, imag,
                     work=None):
        """
        Add the set's forces [N/m] to ``real`` and ``imag``, each (4, n_freq) (pair form only).

        ``omega`` and ``omega_squared`` are (n_freq,) [rad/s, rad^2/s^2]; the excitation's
        real and imaginary parts are (2, n_freq). ``work`` (a :class:`_PairWorkspace`) is
        reused across calls: fresh megabyte temporaries would cost more in page faults than
        the arithmetic itself.
        """
        pairs = self.pairs
        if work is None:
            work = _PairWorkspace(pairs, omega.size)
        d_real, d_imag, scale, spare = work.d_real, work.d_imag, work.scale, work.spare
        # d = |l|^2 - w^2 + i d_imag with d_imag = -2 Re(l) w; scale = 1 / |d|^2.
        np.subtract(self._abs_squared, omega_squared, out=d_real)
        np.multiply(self._minus_twice_real, omega, out=d_imag)
        np.multiply(d_real, d_real, out=scale)
        np.multiply(d_imag, d_imag, out=spare)
        scale += spare
        np.divide(1.0, scale, out=scale)
        # With q = d_imag * scale: 1/d = d_real * scale - i q and i w/d = w q + i w d_real * scale.
        # The real part takes [N0 | N1] . [Re 1/d ; Re i w/d], the imaginary part
        # [-N0 | N1] . [q ; Im i w/d].
        terms_real, terms_imag = work.terms_real, work.terms_imag
        np.multiply(d_real, scale, out=terms_real[:pairs])
        np.multiply(d_imag, scale, out=terms_imag[:pairs])
        np.multiply(terms_imag[:pairs], omega, out=terms_real[pairs:])
        np.multiply(terms_real[:pairs], omega, out=terms_imag[pairs:])
        transfer_real, transfer_imag = work.transfer_real, work.transfer_imag
        np.matmul(self._numerators_real, terms_real, out=transfer_real)
        np.matmul(self._numerators_imag, terms_imag, out=transfer_imag)
        transfer_real = transfer_real.reshape(4, 2, omega.size)
        transfer_imag = transfer_imag.reshape(4, 2, omega.size)
        product = work.product
        for mode in (0, 1):
            e_real, e_imag = excitation_real[mode], excitation_imag[mode]
            g_real, g_imag = transfer_real[:, mode], transfer_imag[:, mode]
            real += np.multiply(g_real, e_real, out=product)
            real -= np.multiply(g_imag, e_imag, out=product)
            imag += np.multiply(g_real, e_imag, out=product)
            imag += np.multiply(g_imag, e_real, out=product)


class _PairWorkspace:
    """Scratch arrays of :meth:`_DecoupledSetResponse.add_response` for one grid size."""

    def __init__(self, pairs, n_freq):
        self.d_real = np.empty((pairs, n_freq))
        self.d_imag = np.empty((pairs, n_freq))
        self.scale = np.empty((pairs, n_freq))
        self.spare = np.empty((pairs, n_freq))
        self.terms_real = np.empty((2 * pairs, n_freq))
        self.terms_imag = np.empty((2 * pairs, n_freq))
        self.transfer_real = np.empty((8, n_freq))
        self.transfer_imag = np.empty((8, n_freq))
        self.product = np.empty((4, n_freq))
