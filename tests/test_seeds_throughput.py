"""benchmarks/tools/seeds_throughput.py: one row per env and reward, with every implementation timed."""

from benchmarks.tools import seeds_throughput


def test_writes_a_row_per_reward_with_each_implementation_and_the_ratio(tmp_path):
    out = tmp_path / "seeds_throughput.md"
    seeds_throughput.main(["--frames", "260", "--repeats", "1", "--n", "2", "--envs", "CartPole-v1",
                           "--out", str(out)])
    rows = [line.split(" | ") for line in out.read_text().splitlines() if line.startswith("| CartPole-v1")]
    assert [row[1] for row in rows] == ["intrinsic", "extrinsic"]
    for row in rows:
        plain, one, two, ratio = (float(cell.strip(" |")) for cell in row[2:])
        assert min(plain, one, two) > 0 and abs(ratio - two / plain) < 0.01
