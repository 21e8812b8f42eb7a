# The case as run, and its DEM simulation.


rule case_yaml:
    # The merged, validated case. It is a param, so editing the case in the config reruns this
    # rule (rerun trigger "params") and, through the new case.yaml, everything downstream.
    output:
        f"{R}/cases/{{case}}/case.yaml",
    log:
        f"{R}/logs/case_yaml/{{case}}.log",
    benchmark:
        f"{R}/benchmarks/case_yaml/{{case}}.tsv"
    localrule: True
    conda:
        "../envs/pipeline.yaml"
    params:
        case=lambda wildcards: CASES[wildcards.case],
    script:
        "../scripts/write_case.py"


rule dem:
    # One DEM run (preparation under load, then the measured shear phase): DIR/manifest.json and
    # DIR/dumps/ (docs/contracts.md). A run whose manifest does not say "complete" fails the job.
    # Interruptions (docs/workflow.md "Interrupted DEM runs"): the case's field table is removed
    # first, so a run killed half way never leaves fields.csv beside a half-rewritten dem/ (the
    # next snakemake reruns dem and coarsegrain); `--continue` then resumes the measured phase
    # from its newest restart file when the decks are the same (else the runner starts over).
    input:
        case=f"{R}/cases/{{case}}/case.yaml",
    output:
        manifest=f"{R}/cases/{{case}}/dem/manifest.json",
    log:
        f"{R}/logs/dem/{{case}}.log",
    benchmark:
        f"{R}/benchmarks/dem/{{case}}.tsv"
    conda:
        "../envs/pipeline.yaml"
    threads: dem_np
    resources:
        mpi_ranks=dem_np,
        tasks=dem_np,
        runtime=dem_runtime,
        mem_mb=dem_mem_mb,
    params:
        outdir=lambda wildcards: f"{case_dir(wildcards.case)}/dem",
        derived=lambda wildcards: " ".join(
            f"{case_dir(wildcards.case)}/fields{ext}"
            for ext in (".csv", ".json", "_blocks.csv.gz")
        ),
        check=os.path.join(SCRIPTS, "check_manifest.py"),
    shell:
        "rm -f {params.derived} && "
        "python -m dem_inputs run {input.case} --out {params.outdir} --np {threads} --continue "
        "> {log} 2>&1 && python {params.check} {output.manifest} >> {log} 2>&1"
