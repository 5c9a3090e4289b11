"""§11 Sinkhorn PML against POT: same value as ot.sinkhorn2(method='sinkhorn_log') to 1e-9, small gap to
exact OT (ot.emd2), autodiff gradient equal to POT's torch backend."""
import unittest
import warnings

import numpy as np
import ot
import torch

import osmi_test_util  # noqa: F401
from sinkhorn import pml_loss, sinkhorn_cost


def pot_cost(src, dst, reg, **kw):
    a = np.full(len(src), 1.0 / len(src))
    b = np.full(len(dst), 1.0 / len(dst))
    c = ot.dist(src, dst, metric="euclidean")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(ot.sinkhorn2(a, b, c, reg, method="sinkhorn_log", **kw)), float(ot.emd2(a, b, c))


class SinkhornTest(unittest.TestCase):
    def test_matches_pot_sinkhorn_log(self):
        rng = np.random.default_rng(0)
        for n_src, n_dst, reg in [(10, 10, 0.01), (10, 7, 0.01), (10, 10, 0.05), (4, 9, 0.2), (10, 10, 0.005)]:
            src, dst = rng.uniform(size=(n_src, 2)), rng.uniform(size=(n_dst, 2))
            want, _ = pot_cost(src, dst, reg)
            got, iters, _ = sinkhorn_cost(torch.from_numpy(src), torch.from_numpy(dst), reg)
            self.assertLessEqual(abs(float(got) - want), 1e-9, (n_src, n_dst, reg))
            self.assertGreaterEqual(iters, 1)

    def test_early_stop_follows_pot_schedule(self):
        # Large reg converges quickly; the check runs at it = 0, 10, 20, ... so iterations = 10k + 1.
        rng = np.random.default_rng(1)
        src, dst = rng.uniform(size=(10, 2)), rng.uniform(size=(10, 2))
        cost, iters, err = sinkhorn_cost(torch.from_numpy(src), torch.from_numpy(dst), 0.5)
        self.assertLess(err, 1e-9)
        self.assertEqual(iters % 10, 1)
        a = b = np.full(10, 0.1)
        _, log = ot.sinkhorn(a, b, ot.dist(src, dst, metric="euclidean"), 0.5, method="sinkhorn_log", log=True)
        self.assertEqual(iters, log["niter"] + 1)
        # a capped run returns the iterate at the cap, as POT does
        want, _ = pot_cost(src, dst, 0.01, numItermax=37)
        got, iters, _ = sinkhorn_cost(torch.from_numpy(src), torch.from_numpy(dst), 0.01, num_iter_max=37)
        self.assertEqual(iters, 37)
        self.assertLessEqual(abs(float(got) - want), 1e-9)

    def test_gap_to_exact_ot(self):
        rng = np.random.default_rng(2)
        gaps = []
        for _ in range(20):
            src, dst = rng.uniform(size=(10, 2)), rng.uniform(size=(10, 2))
            _, exact = pot_cost(src, dst, 0.01)
            got = float(sinkhorn_cost(torch.from_numpy(src), torch.from_numpy(dst), 0.01)[0])
            gaps.append(got - exact)
        gaps = np.array(gaps)
        self.assertGreater(gaps.min(), -1e-4)      # P~ is only approximately feasible
        self.assertLess(gaps.mean(), 2e-3)         # §11 table: mean 8.1e-4, max 3.7e-3 at eps = 0.01
        self.assertLess(gaps.max(), 6e-3)

    def test_gradient_matches_pot_torch_backend(self):
        rng = np.random.default_rng(3)
        src = torch.tensor(rng.uniform(size=(10, 2)), requires_grad=True)
        dst = torch.tensor(rng.uniform(size=(8, 2)))
        ours, _, _ = sinkhorn_cost(src, dst, 0.05)
        (g_ours,) = torch.autograd.grad(ours, src)
        src2 = src.detach().clone().requires_grad_(True)
        a = torch.full((10,), 0.1, dtype=torch.float64)
        b = torch.full((8,), 0.125, dtype=torch.float64)
        c = torch.sqrt(((src2[:, None, :] - dst[None]) ** 2).sum(-1))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            theirs = ot.sinkhorn2(a, b, c, 0.05, method="sinkhorn_log")
        (g_theirs,) = torch.autograd.grad(theirs, src2)
        self.assertLessEqual(abs(float(ours) - float(theirs)), 1e-9)
        torch.testing.assert_close(g_ours, g_theirs, atol=1e-8, rtol=1e-6)
        self.assertGreater(float(g_ours.abs().max()), 1e-3)

    def test_pml_loss_drops_padded_gt_and_averages(self):
        rng = np.random.default_rng(4)
        pred = torch.tensor(rng.uniform(size=(2, 10, 2)))
        gt = torch.tensor(rng.uniform(size=(2, 10, 2)))
        gt[1, 6:] = -1.0  # only 6 valid vertices in sample 1
        loss = pml_loss(pred, gt, grad_eps=0.0)
        want = (float(sinkhorn_cost(pred[0], gt[0])[0]) + float(sinkhorn_cost(pred[1], gt[1, :6])[0])) / 2
        self.assertAlmostEqual(float(loss), want, places=12)

    def test_bad_input(self):
        with self.assertRaisesRegex(ValueError, "point sets must be \\[n, 2\\]"):
            sinkhorn_cost(torch.zeros(3, 3), torch.zeros(3, 2))
        with self.assertRaisesRegex(ValueError, "reg must be > 0"):
            sinkhorn_cost(torch.zeros(3, 2), torch.zeros(3, 2), reg=0.0)


if __name__ == "__main__":
    unittest.main()
