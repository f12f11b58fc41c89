import pytest
import torch

from frsnet.ops.layout import cat_channels, is_channels_last

CL = torch.channels_last


def test_is_channels_last():
    x = torch.randn(2, 3, 4, 5)
    assert not is_channels_last(x)
    assert is_channels_last(x.contiguous(memory_format=CL))
    assert not is_channels_last(torch.randn(2, 1, 4, 5).contiguous(memory_format=CL))  # both layouts at once
    assert not is_channels_last(torch.randn(2, 3, 4))


def _loop_cat(xs):
    """Reference: every output channel copied from its input, one at a time."""
    b, _, h, w = xs[0].shape
    out = torch.zeros(b, sum(x.shape[1] for x in xs), h, w, dtype=xs[0].dtype)
    k = 0
    for x in xs:
        for c in range(x.shape[1]):
            out[:, k] = x[:, c]
            k += 1
    return out


@pytest.mark.parametrize("fmt", [torch.contiguous_format, CL])
def test_cat_channels_values_and_gradients(fmt):
    torch.manual_seed(int(fmt == CL))
    xs = [torch.randn(2, c, 3, 5, dtype=torch.float64).contiguous(memory_format=fmt).requires_grad_() for c in (3, 1, 4)]
    g = torch.randn(2, 8, 3, 5, dtype=torch.float64)
    out = cat_channels(xs)
    torch.testing.assert_close(out, _loop_cat(xs))
    (out * g).sum().backward()
    got = [x.grad.clone() for x in xs]
    for x in xs:
        x.grad = None
    (_loop_cat(xs) * g).sum().backward()
    for a, x in zip(got, xs):
        torch.testing.assert_close(a, x.grad)
        if fmt == CL and x.shape[1] > 1:
            assert is_channels_last(a)  # autograd's torch.cat gives a strided channel slice here


def test_cat_channels_gradcheck():
    xs = tuple(torch.randn(1, c, 2, 3, dtype=torch.float64).contiguous(memory_format=CL).requires_grad_() for c in (2, 3))
    assert torch.autograd.gradcheck(lambda a, b: cat_channels([a, b]), xs)


def test_cat_channels_without_gradients_is_torch_cat():
    xs = [torch.randn(1, 2, 3, 4).contiguous(memory_format=CL) for _ in range(2)]
    with torch.no_grad():
        out = cat_channels(xs)
    assert out.grad_fn is None
    torch.testing.assert_close(out, torch.cat(xs, 1))


def test_channels_last_training_step_mixes_no_layouts():
    """One forward + backward of frsnet_aa_fast in channels_last (as ``train.channels_last`` runs it):
    no elementwise kernel gets a multi-channel NCHW operand beside an NHWC one, the 5-70x slow case."""
    from torch.utils._python_dispatch import TorchDispatchMode

    import frsnet

    def kind(t):
        if not (isinstance(t, torch.Tensor) and t.dim() == 4 and t.shape[1] > 1 and t.shape[2] * t.shape[3] > 1):
            return None
        return "nhwc" if is_channels_last(t) else "nchw" if t.is_contiguous() else None

    mixed = []

    class Watch(TorchDispatchMode):
        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            name = func.overloadpacket.__name__
            if name in ("add", "add_", "mul", "sub", "leaky_relu_backward", "threshold_backward"):
                kinds = {kind(a) for a in args} - {None}
                if len(kinds) > 1:
                    mixed.append(name)
            return func(*args, **(kwargs or {}))

    torch.manual_seed(0)
    model = frsnet.create_model("frsnet_aa_fast").train().to(memory_format=CL)
    left = torch.rand(1, 3, 96, 192).contiguous(memory_format=CL)
    right = torch.roll(left, -4, dims=-1).contiguous(memory_format=CL)
    with Watch():
        loss = sum(p.disp.float().mean() for p in model(left, right))
        loss.backward()
    assert mixed == []
