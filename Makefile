PY = $(VENV)/bin/python
VENV ?= .venv
STAMP = $(VENV)/.installed
# Checked gotcha (TRACKING_NOTES): a batched MJX rollout on CPU can deadlock
# at batch >= 128 with XLA's concurrency-optimised scheduler.
export XLA_FLAGS ?= --xla_cpu_enable_concurrency_optimized_scheduler=false
export MUJOCO_GL ?= egl

.PHONY: install test test-all lint bank

# A fresh machine needs nothing but Python 3.11+: every target that runs
# code installs the virtual environment first.
$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip
	$(VENV)/bin/pip install -q -e ".[video,dev]"
	touch $(STAMP)

install: $(STAMP)

# The suite is mostly XLA compiles, and a compile runs on one core: two
# pytest-xdist workers (whole files each, so module fixtures build once)
# keep both cores of a 2-core CI machine busy. They share the session's
# persistent compile cache (tests/conftest.py). TEST_WORKERS=0: one process.
TEST_WORKERS ?= 2
test: $(STAMP)
	$(PY) -m pytest tests -n $(TEST_WORKERS) --dist loadfile -m "not expensive" --durations=15

# everything, also the tests marked expensive (extra capture compiles: ~15 min more on 2 cores)
test-all: $(STAMP)
	$(PY) -m pytest tests -n $(TEST_WORKERS) --dist loadfile

lint: $(STAMP)
	$(PY) -m ruff check mjxmocap tests experiments

bank: $(STAMP)
	$(PY) -m mjxmocap.motion.build

.PHONY: train-policy bench-sim
# Reduced CPU config (MuJoCo C physics) by default; every clip on a CPU:
# CONFIG=experiments/train_policy_cpu_c.py; on the GPU (MJX): CONFIG=experiments/train_policy_gpu.py
CONFIG ?= experiments/train_policy_cpu.py
POLICY_OUT ?= runs/policy
# RESUME=path/to/policy.msgpack continues a checkpoint (or the shipped policy)
RESUME ?=
train-policy: $(STAMP)
	PYTHONUNBUFFERED=1 $(PY) -m mjxmocap.physics.train --config $(CONFIG) --out $(POLICY_OUT) \
		$(if $(RESUME),--resume $(RESUME))

bench-sim: $(STAMP)
	$(PY) -m experiments.bench_sim

.PHONY: train-vae train-diffusion
# CPU configs by default; on the GPU:
#   make train-vae VAE_CONFIG=experiments/vae_gpu.py
#   make train-diffusion DIFFUSION_CONFIG=experiments/denoiser_gpu.py VAE_OUT=runs/vae
VAE_CONFIG ?= experiments/vae_cpu.py
VAE_OUT ?= runs/vae_cpu
DIFFUSION_CONFIG ?= experiments/denoiser_cpu.py
DIFFUSION_OUT ?= runs/denoiser_cpu
train-vae: $(STAMP)
	PYTHONUNBUFFERED=1 $(PY) -m mjxmocap.models.train_vae --config $(VAE_CONFIG) --out $(VAE_OUT)

train-diffusion: $(STAMP)
	PYTHONUNBUFFERED=1 $(PY) -m mjxmocap.models.train_denoiser --config $(DIFFUSION_CONFIG) \
		--vae $(VAE_OUT)/vae_latest.msgpack --out $(DIFFUSION_OUT)

# Physics-in-the-loop fine-tuning of the shipped denoiser: windows tracked by the
# shipped policy in MJX (models/tracked.py), then a short fine-tune on them.
.PHONY: finetune-diffusion
FINETUNE_OUT ?= runs/denoiser_ft
# The weights to start from (default: the shipped ones). The shipped denoiser is
# already fine-tuned; its pre-fine-tune weights are in git history (assets/models/README.md).
FINETUNE_INIT ?= assets/models/denoiser.msgpack
finetune-diffusion: $(STAMP)
	PYTHONUNBUFFERED=1 $(PY) -m mjxmocap.models.tracked --out runs/tracked/train_denoise.npz
	PYTHONUNBUFFERED=1 $(PY) -m mjxmocap.models.tracked --out runs/tracked/train_denoise_mirror.npz --mirror --seed 1
	PYTHONUNBUFFERED=1 $(PY) -m mjxmocap.models.train_denoiser --config experiments/denoiser_finetune.py \
		--vae assets/models/vae.msgpack --out $(FINETUNE_OUT) --set train.init=$(FINETUNE_INIT)

.PHONY: demo evaluate bench-capture
# The bundled real clip (Sports2D demo, BSD-3; assets/video/) with the shipped weights, offline.
DEMO_OUT ?= demo_out
demo: $(STAMP)
	PYTHONUNBUFFERED=1 $(PY) -m mjxmocap.infer --video assets/video/sports2d_demo.mp4 \
		--calib assets/video/sports2d_demo_calib.toml --out $(DEMO_OUT)

# Held-out motion-bank clips with synthetic detections, every ablation mode.
evaluate: $(STAMP)
	PYTHONUNBUFFERED=1 $(PY) -m mjxmocap.evaluate

bench-capture: $(STAMP)
	PYTHONUNBUFFERED=1 $(PY) -m experiments.bench_capture
