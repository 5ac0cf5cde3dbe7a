"""Episode bags and training data: bag tools, the dataset builder, normalisation, a torch Dataset.

Policy code needs only::

    from hato.data.dataset import HatoDataset, load
    from hato.data.normalize import Normalizer
"""
