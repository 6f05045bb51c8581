"""The main-job figures docs/cyclic.md quotes are those of the transcript liquefy.docs_figures wrote."""
import pytest

from liquefy import docs_figures as df

RUN = """# Commit abc, 2 cores, load average 11.2 10.6 7.3 (1, 5, 15 min) at the start
$ python -m liquefy.cli run experiments/cyclic_stress.toml --out out/x
sample prepared in 1.3 s: e0 = 0.2639, porosity = 0.2088, ID = 0.800 (e_min 0.2566, e_max 0.2928); compaction friction 10 deg, Z = 2.58; cached in out/x/s.npz
stress cycles: initial liquefaction after 4.01 cycles; 9.01 cycles, 427876 steps; history out/x/history.csv, plot out/x/cyclic.png
stopped because: post_cycles (initial liquefaction, then post_cycles more cycles)
wall clock: test 27.2 s, total 818.0 s (sample prepared in 1.3 s; numba compiled for 779 s)
[time: 820.51 s wall, 150.20 s cpu (user + sys)]

$ python -m liquefy.cli run experiments/cyclic_stress.toml --out out/x
sample prepared in 9.9 s: e0 = 0.9999, porosity = 0.5, ID = -1.000 (e_min 0.1, e_max 0.2); second run
[time: 9.99 s wall, 9.99 s cpu (user + sys)]
"""


def test_transcript_figures_reads_the_first_run():
    fig = df.transcript_figures(RUN)
    assert fig == {"e0": "0.2639", "porosity": "0.2088", "ID": "0.800", "e_min": "0.2566", "e_max": "0.2928",
                   "outcome": "initial liquefaction after 4.01 cycles", "N": "4.01", "cycles": "9.01",
                   "steps": "427876", "stopped": "post_cycles", "test_wallclock_s": "27.2", "total_wallclock_s": "818.0",
                   "command_wall_s": "820.51", "command_cpu_s": "150.20", "load_average": "11.2 10.6 7.3"}
    shakedown = RUN.replace("initial liquefaction after 4.01 cycles", "no initial liquefaction (p stayed above 0.05 p0)")
    fig = df.transcript_figures(shakedown)
    assert "N" not in fig and fig["outcome"] == "no initial liquefaction (p stayed above 0.05 p0)"
    # the table round-trips through the document
    doc = f"text\n{df.BEGIN}\n{df.figures_table(fig)}\n{df.END}\nmore"
    assert df.quoted_figures(doc) == fig


@pytest.mark.parametrize("transcript, begin, end", [(df.TRANSCRIPT, df.BEGIN, df.END),
                                                    (df.DENSE_TRANSCRIPT, df.DENSE_BEGIN, df.DENSE_END)])
def test_docs_quote_the_transcript(transcript, begin, end):
    """docs/cyclic.md's tables hold the numbers of the transcripts, every one of them (a hand edit of
    either, or a transcript regenerated without the tables, fails here)."""
    fig = df.transcript_figures(transcript.read_text())
    for key in ("e0", "ID", "e_min", "e_max", "outcome", "cycles", "steps", "stopped"):
        assert key in fig, f"{transcript.name} lacks {key}"
    assert df.quoted_figures(df.CYCLIC_DOC.read_text(), begin, end) == fig
