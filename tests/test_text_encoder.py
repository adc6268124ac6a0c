"""The interpreter's text encoder: padding does not change a text's vector."""

import pytest
import torch

from sb3_polco.interpreter.text_encoder import TextEncoder


def _ids(tokens: list[int], length: int) -> torch.Tensor:
    return torch.tensor(tokens + [0] * (length - len(tokens)))


@pytest.mark.parametrize("pooling", ["max", "last"])
def test_padding_and_batch_neighbours_do_not_change_a_vector(pooling):
    torch.manual_seed(0)
    encoder = TextEncoder(20, 6, 4, pooling).eval()
    assert encoder.output_dim == 4
    short, long = [3, 4, 5], [6, 7, 8, 9, 10, 11, 12]
    alone = encoder(_ids(short, 3)[None])
    in_batch = encoder(torch.stack([_ids(short, 64), _ids(long, 64)]))
    assert alone.shape == (1, encoder.output_dim)
    torch.testing.assert_close(in_batch[0], alone[0])
    assert not torch.allclose(in_batch[0], in_batch[1])
