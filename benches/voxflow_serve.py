"""A client of `voxflow bench isosurface` in serve mode (VOXFLOW_BENCH_SERVE, see
modules/surface/bench.rs), shared by `compare_vtk.py` and `ab_serve.py`: the field is loaded
once, then each request (`ISO THREADS`, or `ISO pair` for two one-thread extractions at once)
is answered by one extraction (marching cubes, gradient normals, no index)."""
import os
import subprocess
import tempfile


class Server:
    """One serve-mode process of `binary`: the analytic `field` at `size` samples per axis,
    or the file `volume`."""

    def __init__(self, binary, field=None, size=None, volume=None):
        env = dict(os.environ, VOXFLOW_BENCH_SERVE="1")
        env.pop("VOXFLOW_BENCH_VOLUME", None)
        if field:
            env["VOXFLOW_BENCH_FIELDS"] = field
        if size:
            env["VOXFLOW_BENCH_SIZES"] = str(size)
        if volume:
            env["VOXFLOW_BENCH_VOLUME"] = volume
        self.out = tempfile.TemporaryDirectory()  # serve mode writes nothing there
        self.p = subprocess.Popen([binary, "bench", "isosurface", "--out", self.out.name],
                                  env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  text=True, bufsize=1)
        ready = self.p.stdout.readline()
        if not ready.startswith("ready"):
            raise SystemExit(f"{binary}: serve mode did not start: {ready!r}")

    def once(self, iso, threads):
        """One extraction: wall ms, CPU ms, triangles, vertices."""
        # (`repr` of a float keeps every digit; a string is sent as given.)
        self.p.stdin.write(f"{iso if isinstance(iso, str) else repr(iso)} {threads}\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline().split()
        if len(line) != 4:
            raise SystemExit(f"voxflow serve: unexpected answer {line!r}")
        return float(line[0]), float(line[1]), int(line[2]), int(line[3])

    def close(self):
        self.p.stdin.close()
        self.p.wait()
        self.out.cleanup()
