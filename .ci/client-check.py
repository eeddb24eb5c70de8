"""A client generated from the OpenAPI document by openapi-python-client drives a live
server: submits a small job, polls it to its end, lists jobs and snapshots, and
downloads a snapshot whose bytes hash to the listed SHA-256.

    python .ci/client-check.py BASE_URL   (run by .ci/api-check)
"""
import hashlib
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DEADLINE_S = 120


def generate(out):
    subprocess.run(
        [
            os.path.join(os.path.dirname(sys.executable), "openapi-python-client"),
            "generate",
            "--path", os.path.join(ROOT, "openapi", "openapi.json"),
            "--config", os.path.join(ROOT, "openapi", "python-client.yaml"),
            "--meta", "none",
            "--output-path", os.path.join(out, "spmhd_client"),
        ],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    sys.path.insert(0, out)


def main(base):
    with tempfile.TemporaryDirectory() as out:
        generate(out)
        from spmhd_client import AuthenticatedClient
        from spmhd_client.api.default import (
            create_job, download_snapshot, get_job, list_jobs, list_snapshots,
        )
        from spmhd_client.models import Job, JobList, RunSpecSod, SnapshotList

        # The server has no tokens: any bearer is ignored.
        client = AuthenticatedClient(base_url=base, token=os.environ.get("SPMHD_TOKEN", "none"))
        job = create_job.sync(client=client, body=RunSpecSod(scene="sod", resolution=50))
        assert isinstance(job, Job), job
        start = time.monotonic()
        while job.status.value in ("queued", "running"):
            assert time.monotonic() - start < DEADLINE_S, f"job {job.id} is still {job.status}"
            time.sleep(0.2)
            job = get_job.sync(client=client, id=job.id)
        assert job.status.value == "succeeded", job.to_dict()

        page = list_jobs.sync(client=client, limit=500)
        assert isinstance(page, JobList) and any(j.id == job.id for j in page.jobs)
        snaps = list_snapshots.sync(client=client, id=job.id)
        assert isinstance(snaps, SnapshotList) and snaps.snapshots, snaps
        last = snaps.snapshots[-1]
        got = download_snapshot.sync_detailed(client=client, id=job.id, index=last.index)
        assert got.status_code == 200, got.status_code
        data = got.parsed.payload.read()
        assert len(data) == last.bytes_ and hashlib.sha256(data).hexdigest() == last.sha256
        print(f"client-check: job {job.id} submitted, polled, listed; "
              f"snapshot {last.index} downloaded ({len(data)} bytes, sha256 matches)")


if __name__ == "__main__":
    main(sys.argv[1])
