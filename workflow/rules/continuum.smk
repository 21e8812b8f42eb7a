# Calibration of the local law, continuum solutions, comparison with DEM, summary.


rule calibrate:
    # The local mu(I) law fitted to the bulk of the homogeneous (plane-shear) calibration runs
    # (calibration.cases, --local-cases) and the nonlocal amplitude A measured on the fields of
    # every case (docs/calibration.md); xi.csv of the direct extraction beside the JSON. Each
    # table's time blocks (fields_blocks.csv.gz, the coarsegrain rule's) are read beside it where
    # its fields.json declares them (the errors' covariance, --bootstrap); tables without them
    # (older, or made elsewhere) still calibrate, on the kernel noise model.
    input:
        fields=expand(f"{R}/cases/{{case}}/fields.csv", case=CASES),
    output:
        f"{R}/calibration.json",
    log:
        f"{R}/logs/calibrate.log",
    benchmark:
        f"{R}/benchmarks/calibrate.tsv"
    conda:
        "../envs/pipeline.yaml"
    params:
        options=calibration_args(),
    shell:
        "python -m continuum calibrate {input.fields} --out {output} {params.options} "
        "> {log} 2>&1"


rule solve:
    # The same flow solved with the local mu(I) law or the nonlocal granular fluidity model.
    input:
        case=f"{R}/cases/{{case}}/case.yaml",
        calibration=f"{R}/calibration.json",
        fields=f"{R}/cases/{{case}}/fields.csv",
    output:
        profile=f"{R}/cases/{{case}}/continuum_{{model}}.csv",
        meta=f"{R}/cases/{{case}}/continuum_{{model}}.json",
    log:
        f"{R}/logs/solve/{{case}}_{{model}}.log",
    benchmark:
        f"{R}/benchmarks/solve/{{case}}_{{model}}.tsv"
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m continuum solve {input.case} --out {output.profile} --model {wildcards.model} "
        "--calibration {input.calibration} --dem-fields {input.fields} --static-ok "
        "> {log} 2>&1"


rule solve_driven:
    # The same models driven by what the DEM measured at the walls instead of the wall speed
    # (continuum solve --drive): the wall shear stress (stress) or the DEM velocities next to
    # the walls (near_wall), so that a model is not blamed for the grains' slip on the walls.
    # A load below mu_s everywhere (--static-ok): the model's static profile, v = 0, flagged.
    input:
        case=f"{R}/cases/{{case}}/case.yaml",
        calibration=f"{R}/calibration.json",
        fields=f"{R}/cases/{{case}}/fields.csv",
    output:
        profile=f"{R}/cases/{{case}}/continuum_{{model}}_{{drive}}.csv",
        meta=f"{R}/cases/{{case}}/continuum_{{model}}_{{drive}}.json",
    log:
        f"{R}/logs/solve/{{case}}_{{model}}_{{drive}}.log",
    benchmark:
        f"{R}/benchmarks/solve/{{case}}_{{model}}_{{drive}}.tsv"
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m continuum solve {input.case} --out {output.profile} --model {wildcards.model} "
        "--calibration {input.calibration} --dem-fields {input.fields} "
        "--drive {wildcards.drive} --static-ok > {log} 2>&1"


rule compare:
    # Every profile of the case against its DEM fields: the models driven by the wall speed
    # (local, nonlocal) and by the measured wall stress / near-wall velocities (local_stress, ...).
    input:
        unpack(comparison_inputs),
    output:
        f"{R}/cases/{{case}}/comparison.json",
    log:
        f"{R}/logs/compare/{{case}}.log",
    benchmark:
        f"{R}/benchmarks/compare/{{case}}.tsv"
    conda:
        "../envs/pipeline.yaml"
    params:
        models=comparison_models,
    shell:
        "python -m continuum compare --dem {input.dem} {params.models} --out {output} "
        "> {log} 2>&1"


rule summarize:
    input:
        expand(f"{R}/cases/{{case}}/comparison.json", case=CASES),
    output:
        f"{R}/summary.json",
    log:
        f"{R}/logs/summarize.log",
    benchmark:
        f"{R}/benchmarks/summarize.tsv"
    localrule: True
    conda:
        "../envs/pipeline.yaml"
    shell:
        "python -m continuum summarize {input} --out {output} > {log} 2>&1"
