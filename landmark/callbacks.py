"""Pictures at every validation and at the end of a run."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import numpy as np
import torch

from landmark.pictures import draw_landmarks, grid, save_png


class LandmarkPictures(L.Callback):
    """Writes `<out>/pictures/step_<N>.png` at each validation and `<out>/landmarks.png` at the end.

    Rows: held-out frames with landmarks; their reconstructions (appearance from the frame below, and, with
    model.transport and paste "target", from the frame itself inside its landmarks' windows);
    those source frames; then one held-out demo over time, to see the landmarks follow the scene.
    """

    def __init__(self, out_dir: str | Path, count: int = 8):
        self.out_dir = Path(out_dir)
        self.count = count

    def picture(self, module) -> np.ndarray:
        dm = module.trainer.datamodule
        frames = dm.picture_frames(self.count)
        sources = torch.roll(frames, 1, dims=0)
        landmarks, recon = module.landmarks_and_reconstructions(frames, sources)
        valid = dm.valid
        d = 0
        steps = np.linspace(0, valid.lengths[d] - 1, self.count).round().astype(int)
        over_time = torch.from_numpy(valid.images[valid.start[d] + steps])
        time_landmarks, _ = module.landmarks_and_reconstructions(over_time, over_time)
        rows = [draw_landmarks(frames.numpy(), landmarks.numpy()), draw_landmarks(recon.numpy(), landmarks.numpy()),
                draw_landmarks(sources.numpy(), np.zeros((self.count, 0, 2))),
                draw_landmarks(over_time.numpy(), time_landmarks.numpy())]
        return grid(rows)

    def on_validation_end(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        if trainer.is_global_zero and not trainer.sanity_checking:
            (self.out_dir / "pictures").mkdir(parents=True, exist_ok=True)
            save_png(self.out_dir / "pictures" / f"step_{trainer.global_step:06d}.png", self.picture(module))

    def on_fit_end(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        if trainer.is_global_zero:
            save_png(self.out_dir / "landmarks.png", self.picture(module))
