"""Self-supervised perception from video demonstrations (Teaching Real Robots §2.4).

video      read a folder of the user's videos / write generated demos (OpenCV), goal images
demos      scripted sim-arm reaching demos, the perception camera (``make-demos``)
triplets   time-contrastive triplet sampler, margin schedule, multi-scale margins, augmentation
model      embedding net: base CNN (small | frozen ResNet-18 trunk) -> 2 conv -> spatial softmax -> FC
tcn        hinge triplet loss, training loop, embeddings, latent reward, Spearman check
reward     LatentGoal: frames -> embeddings, reward to a goal image (used by ``arm-reach-image``)
report     Figs 5-6: PCA latent space coloured by time, reward vs frame
pipeline   ``teachbot perception train``: folder -> model + run directory with report
"""
