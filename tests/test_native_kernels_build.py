"""Every compiled kernel builds wherever there is a C compiler: a C file that stops compiling must fail here,
not turn the kernels' own tests into skips (their kernel() is None only where there is no compiler)."""
import pytest

from somgen.capture import native, vote_native
from somgen.capture.engines import packet
from somgen.scene import mesh_native

pytestmark = pytest.mark.skipif(native.compiler() is None, reason="no C compiler")


@pytest.mark.parametrize("source, flags", [(vote_native.SOURCE, vote_native.FLAGS), (mesh_native.SOURCE, native.PORTABLE)])
def test_the_kernels_compile(source, flags):
    assert native.build(source, flags).exists()    # raises OSError with the compiler's message when it fails


def test_the_kernels_load_for_the_suites(monkeypatch):
    monkeypatch.delenv(mesh_native.DISABLE_ENV, raising=False)
    assert vote_native.kernel() is not None and mesh_native.kernel() is not None


def test_the_packet_kernel_compiles_at_both_widths_and_isas():
    pytest.importorskip("embreex")
    for width, native_isa in ((8, False), (16, False), (8, True)):
        assert packet.kernel(width, native_isa) is not None
