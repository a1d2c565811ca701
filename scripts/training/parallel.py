"""torch.distributed for train.py: one process per GPU (NCCL) or per CPU process (gloo).

Launched by ``torchrun`` (which sets LOCAL_RANK, RANK, WORLD_SIZE and the rendezvous
address), :func:`start` joins the process group: NCCL on ``cuda:LOCAL_RANK`` when CUDA is
available, gloo on the CPU otherwise (``CUDA_VISIBLE_DEVICES=`` forces the CPU). Not launched
by torchrun, it returns the single-process :class:`Group` and nothing else changes.

Every rank walks the same global batches (the same seed, the same shuffling); a rank trains on
its contiguous share of each (:meth:`Group.rows`), which is the deterministic sharding the
global batch needs: a DistributedSampler would regroup the windows into other steps.
"""
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class Group:
    """This process's place: ``rank`` of ``world`` processes, training on ``device``;
    ``launched`` when torchrun started it (then the process group is initialised)."""
    rank: int = 0
    world: int = 1
    device: torch.device = torch.device("cpu")
    launched: bool = False

    @property
    def lead(self) -> bool:
        """Rank 0: the one process that writes checkpoints, ONNX, reports and logs."""
        return self.rank == 0

    def rows(self, n: int) -> slice:
        """This rank's contiguous share of a global batch of ``n`` windows (sizes differ by
        at most one when ``n`` is not divisible by the world size)."""
        return slice(n * self.rank // self.world, n * (self.rank + 1) // self.world)

    def all_sum(self, *values: float) -> list:
        """The sums over all ranks of ``values`` (float64); the values themselves when alone."""
        if not self.launched:
            return list(values)
        t = torch.tensor(values, dtype=torch.float64, device=self.device)
        dist.all_reduce(t)
        return t.tolist()

    def from_lead(self, value: float) -> float:
        """Rank 0's ``value`` on every rank (decisions such as early stopping made once)."""
        if not self.launched:
            return value
        t = torch.tensor([value], dtype=torch.float64, device=self.device)
        dist.broadcast(t, 0)
        return float(t.item())

    def barrier(self) -> None:
        """Wait for every rank (e.g. while rank 0 writes the outputs)."""
        if self.launched:
                dist.barrier(**({"device_ids": [self.device.index]} if self.device.type == "cuda"
                            else {}))


def launched_by_torchrun() -> bool:
    """Whether torchrun (torch.distributed.run) started this process."""
    return "LOCAL_RANK" in os.environ and "WORLD_SIZE" in os.environ


def start() -> Group:
    """Join torchrun's process group (NCCL on GPUs, gloo on CPU); the single-process group
    when not launched by torchrun. ValueError when a rank has no GPU of its own."""
    if not launched_by_torchrun():
        return Group()
    local = int(os.environ["LOCAL_RANK"])
    if torch.cuda.is_available():
        if local >= torch.cuda.device_count():
            raise ValueError(f"LOCAL_RANK {local} but {torch.cuda.device_count()} GPU(s): "
                             f"--nproc_per_node at most the GPUs, or CUDA_VISIBLE_DEVICES= "
                             f"for CPU processes (gloo)")
        device = torch.device("cuda", local)
        torch.cuda.set_device(device)
        dist.init_process_group("nccl")
    else:
        device = torch.device("cpu")
        dist.init_process_group("gloo")
    return Group(dist.get_rank(), dist.get_world_size(), device, True)


def finish(group: Group) -> None:
    """Leave the process group (``destroy_process_group``) when one was joined."""
    if group.launched:
        if dist.is_initialized():
            dist.destroy_process_group()


def error_line(exc: BaseException) -> str:
    """``error: <first line>`` for a failure, prefixed with the rank under torchrun."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if launched_by_torchrun():
        text = (f"rank {os.environ.get('RANK', os.environ['LOCAL_RANK'])} of "
                f"{os.environ['WORLD_SIZE']}: {type(exc).__name__}: {text}")
    return f"error: {text}"
