"""The interpreter's text encoder: padding does not change a text's vector, and the two directions."""

import pytest
import torch

from sb3_polco.interpreter.text_encoder import TextEncoder


def _ids(tokens: list[int], length: int) -> torch.Tensor:
    return torch.tensor(tokens + [0] * (length - len(tokens)))


@pytest.mark.parametrize("pooling", ["max", "last"])
@pytest.mark.parametrize("bidirectional", [False, True])
def test_padding_and_batch_neighbours_do_not_change_a_vector(pooling, bidirectional):
    torch.manual_seed(0)
    encoder = TextEncoder(20, 6, 4, pooling, bidirectional).eval()
    assert encoder.output_dim == (8 if bidirectional else 4)
    short, long = [3, 4, 5], [6, 7, 8, 9, 10, 11, 12]
    alone = encoder(_ids(short, 3)[None])
    in_batch = encoder(torch.stack([_ids(short, 64), _ids(long, 64)]))
    assert alone.shape == (1, encoder.output_dim)
    torch.testing.assert_close(in_batch[0], alone[0])
    assert not torch.allclose(in_batch[0], in_batch[1])


def test_the_backward_direction_reads_the_text_from_its_own_end():
    """The backward half of "last" is the reverse LSTM's output at the first token after reading the text
    from its last token (not from the padding): it equals a reverse pass over the reversed tokens."""
    torch.manual_seed(1)
    encoder = TextEncoder(20, 6, 4, "last", bidirectional=True).eval()
    tokens = [3, 9, 4, 7]
    vector = encoder(_ids(tokens, 12)[None])[0]
    lstm = encoder.lstm
    backward = torch.nn.LSTM(6, 4, batch_first=True)
    backward.load_state_dict({name.replace("_reverse", ""): p for name, p in lstm.state_dict().items()
                              if name.endswith("_reverse")})
    out, _ = backward(encoder.embedding(torch.tensor(tokens[::-1]))[None])
    torch.testing.assert_close(vector[4:], out[0, -1])
    # The backward half has read the whole text: changing its first token changes it.
    assert not torch.allclose(vector[4:], encoder(_ids([5, 9, 4, 7], 12)[None])[0, 4:])
