import pytest

import clutchjudder as cj


@pytest.fixture(scope="session")
def paper_results():
    """One native run per paper lining (default reading), shared by the tests that read them."""
    return {lin: cj.simulate(cj.paper_parameters(lin)) for lin in cj.PAPER_LININGS}
