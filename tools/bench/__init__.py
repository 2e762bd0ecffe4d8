"""VolRay's speed-versus-error benchmark: ``./volray bench [--quick]`` (issue 8).

What it does
------------
1. Builds the scenes of ``scenes.py`` (uniform box, linear ramp, radial sphere, sparse smoke,
   int16 CT phantom, sharp TF peak; on request, ``--scenes mri``, a real brain MRI read from the nilearn
   wheel by ``real_data.py``), one perspective camera each.
2. Computes the float64 reference of each scene (``addon.core.reference.render_reference``: same
   trilinear reconstruction and baked TF table as the GPU, integrated exactly between TF-node crossings) in
   worker processes, cached in ``out/bench/cache`` by a hash of volume, TF table, camera and size.
3. Times VolRay on the GPU (``addon.render.raycast.render_frame`` in a render engine's GPU
   context) for every method of ``methods.py`` (classical pow opacity correction as a
   benchmark-only shader, the guarded extinction form, pre-integration; skipping on/off; early
   termination; R8/R16/R32F storage) at steps 2, 1, 1/2, 1/4, 1/8 voxel: a warm-up frame, then the
   median of several timed frames, which go round the steps of a method so that a change of load on a
   shared machine slows every step alike (wall and process CPU time both kept); compile and setup (upload,
   table builds) timed apart; the
   samples taken (``FrameResult.samples``) counted; max abs error, RMSE, PSNR and share of pixels
   over 0.5/255 (``addon.core.metrics.image_error``) against the reference.
4. Runs the peers, each in its own process, on the same scene, camera and TF: Blender Cycles
   (``peers/cycles.py``), Blender EEVEE (``peers/eevee.py``) and VTK's GPU ray cast mapper
   (``peers/vtk_peer.py``), errors against the same reference.
5. Writes ``out/bench/results.json`` (docs/BENCH_SCHEMA.md), ``out/bench/report.md`` and the PNG
   plots (``pareto_<scene>.png``, ``convergence.png``, ``throughput.png``), with the equal-error table
   (max 8/255 and 4/255, RMSE 0.5/255) and the frame-cost table (step 1 against step 2 voxel).

Two more tools: ``frame_cost.py`` (frames at step 2 and step 1 side by side, with their phase breakdown,
optionally against an older ``raycast.py``) and ``sampling_rules.py`` (plain sampling's midpoint rule
against the old front-value rule in the float64 replay).

Benchmark-only packages (matplotlib, vtk) are in ``tools/bench/requirements.txt`` and are
installed into the project's venv on first use (numpy constrained to the product's pin); the
product's requirements.txt does not list them.

Options: ``--quick`` (128 x 128, 3 runs, smaller sweeps, peers on the CT scene only; a few
minutes), ``--scenes a,b``, ``--peers cycles,eevee,vtk|none``, ``--peer-scenes``, ``--size``,
``--sizes 128,512`` (several sizes in one run), ``--runs``, ``--out``, ``--update-readme``.
"""
