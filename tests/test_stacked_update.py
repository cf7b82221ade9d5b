import torch

from benchmarks.tools.stacked_update import Stack, _batch, batched_layers_independent, bitwise_independent


def test_a_stack_trains_each_seed_as_that_seed_alone_up_to_rounding():
    torch.set_num_threads(1)
    batch = _batch(2)
    together, alone = Stack([0, 1]), Stack([1])
    for _ in range(2):
        together.step(*batch)
        alone.step(*(t[1:2] for t in batch))
    for key, value in alone.params.items(True, True):
        assert torch.allclose(together.params[key][1], value[0], atol=1e-6), key
    untrained = Stack([1]).params["q", "trunk", "0", "weight"][0]
    assert not torch.equal(alone.params["q", "trunk", "0", "weight"][0], untrained)  # the steps moved it


def test_the_bitwise_check_reads_a_stack_of_one_as_itself():
    assert bitwise_independent(1) == (True, 0.0)


def test_in_batched_layers_a_seed_trains_the_same_whatever_neighbours_and_slot_share_its_stack():
    torch.set_num_threads(1)
    _, with_other_neighbours = batched_layers_independent(4)
    assert with_other_neighbours
