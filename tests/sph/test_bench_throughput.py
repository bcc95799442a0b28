"""``fountain_bench throughput`` runs and prints its table (numbers are printed, never asserted)."""
from fountain_sim.bench import main


def test_throughput_prints_a_row_per_case(capsys):
    assert main(["throughput", "--scenes", "dam_break,fountain", "--sizes", "1500", "--steps", "2"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith(("dam_break", "fountain"))]
    assert len(rows) == 2
    for row in rows:
        assert "density=" in row and "emission=" in row
        assert float(row.split()[3]) > 0.0  # ms/step
