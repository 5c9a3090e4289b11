"""The benchmark report generators (bench/report_kernels.py, bench/report_model.py) on synthetic
Google Benchmark / osmi bench / model_peer JSON: row order under random interleaving, the ratios,
and the pairing of alternating model rounds. The numbers are chosen so every ratio is exact."""
import json
import os
import subprocess
import sys
import tempfile
import unittest

import osmi_test_util

ROOT = os.path.dirname(osmi_test_util.MODELS)
BENCH = os.path.join(ROOT, "bench")


def gbench(name, family, instance, gflops, real=1.0, cpu=1.0, rep=0):
    return {"name": name, "family_index": family, "per_family_instance_index": instance,
            "run_type": "iteration", "repetition_index": rep, "threads": 1, "real_time": real,
            "cpu_time": cpu, "GFLOPS": gflops, "peak_GFLOPS": 80.0, "count": 1}


def context(interleaved):
    return {"date": "2026-12-21", "num_cpus": 2, "mhz_per_cpu": 2445, "load_avg": [0, 0, 0],
            "fma_peak_avx2_gflops_1core": "80.0", "fma_peak_avx512_gflops_1core": "0",
            "osmi_random_interleaving": "true" if interleaved else "false", "eigen_simd": "AVX"}


class ReportKernelsTest(unittest.TestCase):
    def run_report(self, benchmarks, interleaved=True, conv=(), torch_backbone=None):
        with tempfile.TemporaryDirectory() as d:
            g, c = os.path.join(d, "g.json"), os.path.join(d, "c.json")
            with open(g, "w") as f:
                json.dump({"context": context(interleaved), "benchmarks": benchmarks}, f)
            with open(c, "w") as f:
                json.dump({"context": context(interleaved), "benchmarks": list(conv)}, f)
            md, js = os.path.join(d, "r.md"), os.path.join(d, "r.json")
            extra = []
            if torch_backbone is not None:
                extra = [os.path.join(d, "t.json")]
                with open(extra[0], "w") as f:
                    json.dump(torch_backbone, f)
            subprocess.run([sys.executable, os.path.join(BENCH, "report_kernels.py"), md, js, g, c, *extra],
                           check=True, cwd=ROOT, capture_output=True)
            with open(md) as f, open(js) as h:
                return f.read(), json.load(h)

    def test_rows_follow_registration_order_not_completion_order(self):
        # Completion order (what an interleaved run writes) puts the second shape first.
        b = [gbench("gemm/onednn/10x8x8/threads:1/real_time", 3, 0, 40.0),
             gbench("gemm/ours_avx2/10x8x8/threads:1/real_time", 2, 0, 60.0),
             gbench("gemm/onednn/20x8x8/threads:1/real_time", 1, 0, 50.0),
             gbench("gemm/ours_avx2/20x8x8/threads:1/real_time", 0, 0, 40.0, rep=0),
             gbench("gemm/ours_avx2/20x8x8/threads:1/real_time", 0, 0, 20.0, rep=1)]
        md, js = self.run_report(b)
        rows = [l for l in md.splitlines() if l.startswith("| 10x8x8") or l.startswith("| 20x8x8")]
        self.assertEqual([r.split(" | ")[0] for r in rows], ["| 20x8x8", "| 10x8x8"])
        # Best repetition: 40 (not 20) against oneDNN's 50; 60 against 40.
        self.assertIn("| 0.80× |", rows[0])
        self.assertIn("| 1.50× |", rows[1])
        self.assertEqual(list(js["gemm"]), ["20x8x8/t1", "10x8x8/t1"])
        self.assertIn("random interleaved order", md)

    def test_cache_probes_pair_with_their_full_size_layer(self):
        conv = [gbench("conv/ours_avx2/dn0_3x3_3-32/threads:1/real_time", 0, 0, 40.0),
                dict(gbench("conv/ours_avx2/dn0_3x3_3-32/threads:2/real_time", 0, 1, 60.0), threads=2),
                gbench("probe/ours_avx2/dn0_3x3_3-32@120x160/threads:1/real_time", 1, 0, 50.0),
                dict(gbench("probe/ours_avx2/dn0_3x3_3-32@120x160/threads:2/real_time", 1, 1, 90.0), threads=2),
                gbench("probe/ours_avx2/dnX_1x1@30x40/threads:1/real_time", 2, 0, 10.0)]
        md, js = self.run_report([], conv=conv)
        probes = md.split("## Cache probes", 1)[1].split("\n## ", 1)[0]
        rows = [l for l in probes.splitlines() if l.startswith("| dn")]
        self.assertEqual(len(rows), 3)
        self.assertEqual(rows[0], "| dn0_3x3_3-32 | 120x160 | 1 | 40.0 | 50.0 | 1.25× |")
        self.assertEqual(rows[1], "| dn0_3x3_3-32 | 120x160 | 2 | 60.0 | 90.0 | 1.50× |")
        self.assertEqual(rows[2], "| dnX_1x1 | 30x40 | 1 | — | 10.0 | — |")  # no full-size row
        self.assertEqual(js["probe"]["dn0_3x3_3-32@120x160/t2"], [60.0, 90.0])
        # Without probes, no section.
        md, _ = self.run_report([], conv=conv[:2])
        self.assertNotIn("Cache probes", md)

    def test_pytorch_backbone_is_a_rate_over_the_backbone_flops(self):
        # ours: 50 GFLOP/s over 2 ms (time_unit ms) = 100 MFLOP; PyTorch's fastest run of its
        # fastest variant at 1 thread is 4 ms (25 GFLOP/s), at 2 threads 2.5 ms (40 GFLOP/s).
        conv = [dict(gbench("backbone/ours_winograd4_avx2/darknet53_480x640/threads:1/real_time", 0, 0, 50.0,
                            real=2.0, cpu=2.0), time_unit="ms"),
                dict(gbench("backbone/ours_winograd4_avx2/darknet53_480x640/threads:2/real_time", 0, 1, 50.0,
                            real=2.0, cpu=2.0), time_unit="ms", threads=2)]
        torch = {"torch": "1.13", "part": "backbone", "rows": [
            {"threads": 1, "variant": "eager", "median_ms": 9.0, "min_ms": 8.0},
            {"threads": 1, "variant": "frozen", "median_ms": 5.0, "min_ms": 4.0},
            {"threads": 2, "variant": "frozen", "median_ms": 3.0, "min_ms": 2.5}]}
        md, js = self.run_report([], conv=conv, torch_backbone=torch)
        section = md.split("## Darknet-53 backbone", 1)[1]
        self.assertIn("and PyTorch", section.splitlines()[0])
        row1 = next(l for l in section.splitlines() if l.startswith("| darknet53_480x640 | 1 |"))
        row2 = next(l for l in section.splitlines() if l.startswith("| darknet53_480x640 | 2 |"))
        self.assertIn("| 25.0 |", row1)
        self.assertIn("| 2.00× |", row1)  # winograd4 / pytorch
        self.assertIn("| 40.0 |", row2)
        self.assertIn("| 1.25× |", row2)
        self.assertEqual(js["torch_backbone"]["part"], "backbone")
        # Without the file the column is absent.
        md, _ = self.run_report([], conv=conv)
        self.assertNotIn("pytorch", md.split("## Darknet-53 backbone", 1)[1])

    def test_one_thread_rate_counts_thread_cpu_time(self):
        # Half of the wall time was lost to another process: the 1-thread rate doubles.
        b = [gbench("gemm/ours_avx2/4x8x8/threads:1/real_time", 0, 0, 30.0, real=2.0, cpu=1.0),
             gbench("gemm/onednn/4x8x8/threads:1/real_time", 1, 0, 40.0)]
        md, _ = self.run_report(b, interleaved=False)
        row = next(l for l in md.splitlines() if l.startswith("| 4x8x8"))
        self.assertIn("| 60.0 | 40.0 |", row)
        self.assertIn("| 1.50× |", row)
        self.assertIn("| 75% |", row)  # 60 of the 80 GFLOP/s probe
        self.assertNotIn("random interleaved order", md)


class ReportModelTest(unittest.TestCase):
    def write(self, d, name, doc):
        path = os.path.join(d, name)
        with open(path, "w") as f:
            json.dump(doc, f)
        return path

    def osmi(self, d, name, threads, p50):
        return self.write(d, name, {"threads": threads, "isa": "avx2", "iters": 10,
                                    "steady_ms": {"p50": p50}, "build_commit": "abc"})

    def torch(self, d, name, threads, medians):
        return self.write(d, name, {"torch": "1.13", "rows": [
            {"threads": threads, "variant": v, "median_ms": m} for v, m in medians.items()]})

    def report(self, d, osmi, torch):
        peak = os.path.join(d, "peak.txt")
        with open(peak, "w") as f:
            f.write("openblas core: Haswell\n"
                    "measured single-core FMA peak: avx2 50.0 GFLOP/s (no AVX-512 on this CPU)\n")
        count = self.write(d, "count.json", {"macs": 25e9})
        md, js = os.path.join(d, "m.md"), os.path.join(d, "m.json")
        res = subprocess.run([sys.executable, os.path.join(BENCH, "report_model.py"), "--peak", peak,
                              "--osmi", *osmi, "--torch", *torch, "--count", count,
                              "--md", md, "--json", js], cwd=ROOT, capture_output=True, text=True)
        if res.returncode:
            return res, None, None
        with open(md) as f, open(js) as h:
            return res, f.read(), json.load(h)

    def test_rounds_pair_in_order_and_each_side_takes_its_best_round(self):
        with tempfile.TemporaryDirectory() as d:
            osmi = [self.osmi(d, "o11.json", 1, 1000.0), self.osmi(d, "o12.json", 2, 500.0),
                    self.osmi(d, "o21.json", 1, 800.0), self.osmi(d, "o22.json", 2, 625.0)]
            torch = [self.torch(d, "t11.json", 1, {"eager": 2000.0, "frozen": 1600.0}),
                     self.torch(d, "t12.json", 2, {"eager": 1000.0}),
                     self.torch(d, "t21.json", 1, {"eager": 2400.0, "frozen": 1800.0}),
                     self.torch(d, "t22.json", 2, {"eager": 750.0})]
            res, md, js = self.report(d, osmi, torch)
            self.assertEqual(res.returncode, 0, res.stderr)
            r1, r2 = js["rows"]
            self.assertEqual((r1["threads"], r1["osmi_p50_ms"], r1["torch_best_ms"]), (1, 800.0, 1600.0))
            self.assertEqual(r1["torch_best_variant"], "frozen")
            self.assertEqual(r1["speedup_vs_torch"], 2.0)
            self.assertEqual(r1["speedup_per_round"], [1.6, 2.25])
            self.assertEqual((r2["osmi_p50_ms"], r2["torch_best_ms"]), (500.0, 750.0))
            self.assertEqual(r2["speedup_per_round"], [2.0, 1.2])
            # 25 GMAC = 50 GFLOP in 0.8 s = 62.5 GFLOP/s over the 50 GFLOP/s core: 125%.
            self.assertAlmostEqual(r1["osmi_pct_peak"], 125.0)
            self.assertIn("| 1 | 800.0 | 1600.0 (frozen) | 2.00× | 1.60×, 2.25× | 125% |", md)
            self.assertIn("OpenBLAS kernels Haswell", md)
            self.assertEqual(js["openblas_core"], "Haswell")

    def test_one_peer_file_serves_every_osmi_run_as_before(self):
        with tempfile.TemporaryDirectory() as d:
            both = self.write(d, "t.json", {"torch": "1.13", "rows": [
                {"threads": 1, "variant": "eager", "median_ms": 300.0},
                {"threads": 2, "variant": "eager", "median_ms": 200.0}]})
            res, _, js = self.report(d, [self.osmi(d, "a.json", 1, 100.0), self.osmi(d, "b.json", 2, 80.0)], [both])
            self.assertEqual(res.returncode, 0, res.stderr)
            self.assertEqual([r["speedup_vs_torch"] for r in js["rows"]], [3.0, 2.5])

    def test_mismatched_file_counts_fail_with_one_line(self):
        with tempfile.TemporaryDirectory() as d:
            osmi = [self.osmi(d, "a.json", 1, 100.0), self.osmi(d, "b.json", 2, 80.0),
                    self.osmi(d, "c.json", 1, 90.0)]
            torch = [self.torch(d, "t1.json", 1, {"eager": 1.0}), self.torch(d, "t2.json", 2, {"eager": 1.0})]
            res, _, _ = self.report(d, osmi, torch)
            self.assertNotEqual(res.returncode, 0)
            self.assertIn("3 --osmi files need 1 or 3 --torch files, got 2", res.stderr)
            # A PyTorch run at another thread count cannot be paired.
            res, _, _ = self.report(d, osmi[:1], [self.torch(d, "t3.json", 2, {"eager": 1.0})])
            self.assertIn("no PyTorch run at 1 threads", res.stderr)


if __name__ == "__main__":
    unittest.main()
